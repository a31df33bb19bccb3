"""The controller interface (ros2_control style: activate / update / deactivate, switched at cycle
boundaries by the caller) and the per-cycle input every controller receives.

Controllers are pure and bus-free: the same objects run in the daemon, the lock-step experiment runner and
unit tests. None reads emulator ground truth: q is the (quantised) measurement, qd and f_ext come from the
observer.
"""

from __future__ import annotations

from typing import Protocol

from wamrt.control.impedance import ImpedanceParams
from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.linalg2 import Vec2
from wamrt.trajectory import CartesianRef
from wamrt.values import Value


class ControlInput(Value):
    """Everything a controller may use in one cycle (a value class: ``wamrt.values``)."""

    FIELDS = ("t", "dt", "q", "qd", "f_ext", "ref", "terms", "impedance", "dtau", "friction", "injection")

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
    dtau: Vec2
    """Torque the compensator predicts the nominal model misses (N m); add to the model's torque."""
    friction: Vec2
    """Joint friction the controller compensates, N m (``ControlPipeline``: the nominal friction along the
    reference's joint rates, ``wamrt.model.dynamics.friction_feedforward``; default: ``terms.F``)."""
    injection: Vec2
    """The observer's correction of its rate estimate over the last step, rad/s^2 (``ObserverOutput``)."""

    def __init__(
        self,
        t: float,
        dt: float,
        q: Vec2,
        qd: Vec2,
        f_ext: Vec2,
        ref: CartesianRef,
        terms: DynamicsTerms,
        impedance: ImpedanceParams,
        dtau: Vec2 = (0.0, 0.0),
        friction: Vec2 | None = None,
        injection: Vec2 = (0.0, 0.0),
    ) -> None:
        self.t = t
        self.dt = dt
        self.q = q
        self.qd = qd
        self.f_ext = f_ext
        self.ref = ref
        self.terms = terms
        self.impedance = impedance
        self.dtau = dtau
        self.friction = terms.F if friction is None else friction
        self.injection = injection

    def with_f_ext(self, f_ext: Vec2) -> ControlInput:
        """The same input with another force estimate (N, world x, z)."""
        return ControlInput(
            self.t,
            self.dt,
            self.q,
            self.qd,
            f_ext,
            self.ref,
            self.terms,
            self.impedance,
            self.dtau,
            self.friction,
            self.injection,
        )


class Controller(Protocol):
    """A joint-torque controller."""

    name: str

    @property
    def s(self) -> Vec2:
        """The sliding variable of the last update, m/s, world x-z (sliding-mode controllers; (0, 0) for
        the others)."""
        ...

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Seed internal state from the current state so the first update is bumpless."""

    def update(self, inp: ControlInput) -> Vec2:
        """Joint torque command (N m) for this cycle."""
        ...

    def deactivate(self) -> None:
        """Release internal state."""


class TorqueCompensator(Protocol):
    """What predicts the torque the nominal model misses (the paper's neural compensator,
    ``wamrt.compensator.network.NeuralCompensator``)."""

    def predict(self, q: Vec2, qd: Vec2, qdd: Vec2) -> Vec2:
        """dtau (N m) at joint angles q (rad), rates qd (rad/s) and accelerations qdd (rad/s^2)."""
        ...
