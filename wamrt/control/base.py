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

_CONTROLINPUT_FIELDS = (
    "t",
    "dt",
    "q",
    "qd",
    "f_ext",
    "ref",
    "terms",
    "impedance",
    "dtau",
)


class ControlInput:
    """Everything a controller may use in one cycle.

    A plain class, not a NamedTuple: compiled (``wamrt.native``), its construction and field reads are
    native, where a NamedTuple's ``__new__`` runs interpreted and each field read is a generic lookup.
    Equal when every field is; not a tuple (no unpacking or indexing).
    """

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

    def fields(
        self,
    ) -> tuple[float, float, Vec2, Vec2, Vec2, CartesianRef, DynamicsTerms, ImpedanceParams, Vec2]:
        """(t, dt, q, qd, f_ext, ref, terms, impedance, dtau)."""
        return (self.t, self.dt, self.q, self.qd, self.f_ext, self.ref, self.terms, self.impedance, self.dtau)

    def with_f_ext(self, f_ext: Vec2) -> ControlInput:
        """The same input with another force estimate (N, world x, z)."""
        return ControlInput(
            self.t, self.dt, self.q, self.qd, f_ext, self.ref, self.terms, self.impedance, self.dtau
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, ControlInput) and self.fields() == other.fields()

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            "ControlInput("
            + ", ".join(f"{k}={v!r}" for k, v in zip(_CONTROLINPUT_FIELDS, self.fields(), strict=True))
            + ")"
        )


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
