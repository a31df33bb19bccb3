"""The controller interface (ros2_control style: activate / update / deactivate, switched at cycle
boundaries by the caller) and the per-cycle input every controller receives.

Controllers are pure and bus-free: the same objects run in the daemon, the lock-step experiment runner and
unit tests. None reads emulator ground truth: q is the (quantised) measurement, qd and f_ext come from the
observer.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from wamrt.control.impedance import ImpedanceParams
from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.linalg2 import Vec2
from wamrt.trajectory import CartesianRef


class ControlInput(NamedTuple):
    """Everything a controller may use in one cycle."""

    t: float
    """Scenario time, s."""
    dt: float
    """Control period, s."""
    q: Vec2
    """Measured joint angles, rad."""
    qd: Vec2
    """Estimated joint rates, rad/s."""
    f_ext: Vec2
    """Estimated force of the environment on the tool, world (x, z), N."""
    ref: CartesianRef
    """Reference tool point and derivatives (m, m/s, m/s^2)."""
    terms: DynamicsTerms
    """Nominal-model terms at (q, qd), computed once per cycle by the caller."""
    impedance: ImpedanceParams
    """Effective (ramped) target impedance."""
    dtau: Vec2 = (0.0, 0.0)
    """Torque the compensator predicts the nominal model misses (N m); add to the model's torque."""


class Controller(Protocol):
    """A joint-torque controller."""

    name: str

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Seed internal state from the current state so the first update is bumpless."""

    def update(self, inp: ControlInput) -> Vec2:
        """Joint torque command (N m) for this cycle."""
        ...

    def deactivate(self) -> None:
        """Release internal state."""

    def telemetry(self) -> dict[str, float | list[float]]:
        """Internal values worth publishing (e.g. the sliding variable s)."""
        ...
