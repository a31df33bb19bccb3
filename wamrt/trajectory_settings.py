"""The settings of the paper's reference (a scenario's ``[trajectory]`` table): ``wamrt.trajectory``'s
``PaperTrajectory`` is built from them.

Interpreted, not compiled (``wamrt.native``): mypyc would strip the annotations msgspec reads. Positions m,
time s, angular frequency rad/s, phase rad.
"""

from __future__ import annotations

from wamrt.settings import Settings


class TrajectorySettings(Settings, frozen=True):
    """The paper's reference (Sec. 4.1, Eqs. 17-20); every value can be overridden."""

    x0: float = -0.4691
    z0: float = 0.1193
    t_switch: float = 2.0
    x_contact: float = 0.1
    amplitude: float = 0.1
    omega: float = 1.272
    phase: float = -1.878
    z_offset: float = 0.5382
    use_printed: bool = False
    """Use the paper's printed phase-1 coefficients (discontinuous by 0.5 mm at t_switch)."""
