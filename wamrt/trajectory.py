"""The paper's Cartesian reference (Sec. 4.1, Eqs. 17-20), typos fixed.

World frame x forward, z up; positions m, velocities m/s, accelerations m/s^2; t in s from the start of the
scenario.

Phase 1 (0 <= t <= 2 s) is a quintic per axis. The printed coefficients end at (0.1005, 0.6001), 0.5 mm
off phase 2's start, so the reference would jump; the project recomputes each quintic exactly from the
printed start (x0 = -0.4691, z0 = +0.1193, at rest) to phase 2's position, velocity and acceleration at
t = 2 s, which makes the reference C2-continuous. The recomputed coefficients differ from the printed ones
by under 1 % (``PRINTED_PHASE1`` keeps the printed ones for comparison).

Phase 2 (t > 2 s): x = 0.1, z = 0.1 sin(1.272 t - 1.878) + 0.5382, continued beyond 10 s.
Before t = 0 the reference holds the start point.
"""

from __future__ import annotations

import math

from wamrt.model.linalg2 import Vec2
from wamrt.trajectory_settings import TrajectorySettings
from wamrt.values import Value

PRINTED_PHASE1 = {
    "x": (-0.4691, 0.0, 0.0, 0.7114, -0.5335, 0.1067),
    "z": (0.1193, 0.0, 0.0, 0.4759, -0.3381, 0.0651),
}
"""The paper's phase-1 coefficients, lowest power first (with the x0/z0 typos fixed)."""


class CartesianRef(Value):
    """Reference tool point and its first two derivatives, world (x, z) (a value class: ``wamrt.values``)."""

    FIELDS = ("x", "xd", "xdd")

    x: Vec2
    """m"""
    xd: Vec2
    """m/s"""
    xdd: Vec2
    """m/s^2"""

    def __init__(self, x: Vec2, xd: Vec2, xdd: Vec2) -> None:
        self.x = x
        self.xd = xd
        self.xdd = xdd


def quintic(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, T: float) -> tuple[float, ...]:
    """Coefficients c0..c5 of the quintic through the given boundary values at 0 and T."""
    c0, c1, c2 = p0, v0, a0 / 2.0
    T2, T3 = T * T, T * T * T
    # Remaining conditions on c3, c4, c5 (closed-form solution of the 3x3 system).
    h = p1 - (c0 + c1 * T + c2 * T2)
    hv = v1 - (c1 + 2.0 * c2 * T)
    ha = a1 - 2.0 * c2
    c3 = (20.0 * h - (8.0 * hv) * T + ha * T2) / (2.0 * T3)
    c4 = (-30.0 * h + (14.0 * hv) * T - 2.0 * ha * T2) / (2.0 * T3 * T)
    c5 = (12.0 * h - 6.0 * hv * T + ha * T2) / (2.0 * T3 * T2)
    return (c0, c1, c2, c3, c4, c5)


def _poly(c: tuple[float, ...], t: float) -> tuple[float, float, float]:
    p = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1]
    a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2]
    return p, v, a


class PaperTrajectory:
    """The paper's reference, from its settings (a scenario's ``[trajectory]`` table), copied into native
    attributes: ``TrajectorySampler.sample`` reads them every cycle."""

    def __init__(self, settings: TrajectorySettings | None = None) -> None:
        s = settings or TrajectorySettings()
        self.settings = s
        self.x0: float = s.x0
        self.z0: float = s.z0
        self.t_switch: float = s.t_switch
        self.x_contact: float = s.x_contact
        self.amplitude: float = s.amplitude
        self.omega: float = s.omega
        self.phase: float = s.phase
        self.z_offset: float = s.z_offset
        self.use_printed: bool = s.use_printed

    def phase2(self, t: float) -> CartesianRef:
        s = math.sin(self.omega * t + self.phase)
        c = math.cos(self.omega * t + self.phase)
        a, w = self.amplitude, self.omega
        return CartesianRef((self.x_contact, a * s + self.z_offset), (0.0, a * w * c), (0.0, -a * w * w * s))

    def coefficients(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """Phase-1 quintic coefficients for (x, z), lowest power first."""
        if self.use_printed:
            return PRINTED_PHASE1["x"], PRINTED_PHASE1["z"]
        end = self.phase2(self.t_switch)
        T = self.t_switch
        cx = quintic(self.x0, 0.0, 0.0, end.x[0], end.xd[0], end.xdd[0], T)
        cz = quintic(self.z0, 0.0, 0.0, end.x[1], end.xd[1], end.xdd[1], T)
        return cx, cz

    def sampler(self) -> TrajectorySampler:
        return TrajectorySampler(self)

    def sample(self, t: float) -> CartesianRef:
        return TrajectorySampler(self).sample(t)


class TrajectorySampler:
    """A trajectory with its coefficients precomputed: ``sample(t)`` costs about a microsecond."""

    def __init__(self, traj: PaperTrajectory) -> None:
        self.traj = traj
        self._cx, self._cz = traj.coefficients()

    def sample(self, t: float) -> CartesianRef:
        tr = self.traj
        if t >= tr.t_switch:
            return tr.phase2(t)
        t = max(t, 0.0)
        px, vx, ax = _poly(self._cx, t)
        pz, vz, az = _poly(self._cz, t)
        return CartesianRef((px, pz), (vx, vz), (ax, az))
