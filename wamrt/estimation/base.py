"""The observer interface: from measured joint angles and the applied torque, estimates of the joint rates
and of the external force on the tool.
"""

from __future__ import annotations

from typing import Protocol

from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.values import Value


class ObserverOutput(Value):
    """An observer's estimates at one cycle (a value class: ``wamrt.values``)."""

    FIELDS = ("qd_hat", "f_ext_hat", "tau_ext_hat", "q_hat", "injection")

    qd_hat: Vec2
    """Estimated joint rates, rad/s."""
    f_ext_hat: Vec2
    """Estimated force of the environment on the tool, world (x, z), N."""
    tau_ext_hat: Vec2
    """Estimated external joint torque J^T F_ext, N m."""
    q_hat: Vec2
    """Filtered joint angles, rad."""
    injection: Vec2
    """The observer's own correction of its rate estimate over the last step, rad/s^2: x2hat' less the
    model's acceleration and the disturbance estimate (the injection terms of the paper's Eq. 29; zero for
    an observer without one)."""

    def __init__(
        self,
        qd_hat: Vec2,
        f_ext_hat: Vec2,
        tau_ext_hat: Vec2,
        q_hat: Vec2,
        injection: Vec2 = (0.0, 0.0),
    ) -> None:
        self.qd_hat = qd_hat
        self.f_ext_hat = f_ext_hat
        self.tau_ext_hat = tau_ext_hat
        self.q_hat = q_hat
        self.injection = injection


class Observer(Protocol):
    """Every observer has these members; the ones a simple observer has no notion of have a neutral
    value (``stuck`` all False, ``free_motion`` ignored, ``cached_terms`` None)."""

    name: str
    free_motion: bool
    """Set by the loop while the arm is known to be in free space (joint-space moves, a task's first
    moments from rest)."""

    @property
    def stuck(self) -> tuple[bool, bool]:
        """Per joint: the last update found it stuck in friction (at rest, its share of the external torque
        unobservable within its stiction)."""
        ...

    def cached_terms(self, model: PlanarWamModel, q: Vec2, qd: Vec2) -> DynamicsTerms | None:
        """The nominal terms of ``model`` at (q, qd), if the last update computed exactly those, else None."""
        ...

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Start from a known state (rad, rad/s) with zero disturbance estimate."""

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        """Advance by dt (s) given the measurement q_meas (rad) and the torque tau (N m) applied over the
        last period; ``dtau`` is the compensator's correction to the nominal model (N m)."""
        ...

    def gains(self) -> dict[str, list[float]]:
        """Current (adaptive) gains for telemetry."""
        ...
