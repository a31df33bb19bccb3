"""Debugging pseudo-observers that read the emulator's ground truth (joint rates and contact force).

Never use them to judge an observer. ``truth`` is the "oracle" upper bound of the controllers' performance;
``truth-velocity`` and ``truth-force`` replace one of a real observer's two outputs with ground truth, which
tells which estimate's error a controller's impedance error comes from.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_backend.world import Truth
from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.estimation.neutral import NeutralMembers
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.kinematics import jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


def _true_force(model: PlanarWamModel, tr: Truth, q: Vec2) -> tuple[Vec2, Vec2]:
    """The true contact force on the tool (world x-z, N) and its joint torque J(q)^T F (N m)."""
    f = tr.f_contact
    return f, la.tmatvec(jacobian(model, q), f)


class TruthObserver(NeutralMembers):
    """Returns the true qd (rad/s) and the true contact force on the tool (world x-z, N)."""

    name = "truth"

    def __init__(self, model: PlanarWamModel, truth: Callable[[], Truth]) -> None:
        self._model = model
        self._truth = truth

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Nothing to reset."""

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        tr = self._truth()
        f, tau_ext = _true_force(self._model, tr, q_meas)
        return ObserverOutput(tr.qd, f, tau_ext, q_meas)

    def gains(self) -> dict[str, list[float]]:
        return {}


class PartialTruthObserver:
    """A real observer with one output replaced by ground truth: ``replace`` is ``velocity`` (the true qd,
    rad/s) or ``force`` (the true contact force on the tool, world x-z, N, and its joint torque)."""

    def __init__(
        self, inner: Observer, model: PlanarWamModel, truth: Callable[[], Truth], replace: str
    ) -> None:
        if replace not in ("velocity", "force"):
            raise ValueError(f"replace must be 'velocity' or 'force', got {replace!r}")
        self.inner = inner
        self.name = f"truth-{replace}"
        self._model = model
        self._truth = truth
        self._velocity = replace == "velocity"

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        self.inner.reset(q, qd)

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        out = self.inner.update(q_meas, tau, dt, dtau)
        tr = self._truth()
        if self._velocity:
            return ObserverOutput(tr.qd, out.f_ext_hat, out.tau_ext_hat, out.q_hat)
        f, tau_ext = _true_force(self._model, tr, q_meas)
        return ObserverOutput(out.qd_hat, f, tau_ext, out.q_hat)

    def gains(self) -> dict[str, list[float]]:
        return self.inner.gains()

    @property
    def stuck(self) -> tuple[bool, bool]:
        return self.inner.stuck

    @property
    def free_motion(self) -> bool:
        return self.inner.free_motion

    @free_motion.setter
    def free_motion(self, value: bool) -> None:
        self.inner.free_motion = value

    def cached_terms(self, model: PlanarWamModel, q: Vec2, qd: Vec2) -> DynamicsTerms | None:
        return self.inner.cached_terms(model, q, qd)
