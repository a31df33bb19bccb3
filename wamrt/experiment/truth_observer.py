"""A debugging pseudo-observer that reads the emulator's ground truth (joint rates and contact force).

Never use it to judge an observer; it is the "oracle" upper bound of the controllers' performance.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_backend.world import Truth
from wamrt.estimation.base import ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.kinematics import jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


class TruthObserver:
    """Returns the true qd (rad/s) and the true contact force on the tool (world x-z, N)."""

    name = "truth"

    def __init__(self, model: PlanarWamModel, truth: Callable[[], Truth]) -> None:
        self._model = model
        self._truth = truth

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Nothing to reset."""

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        tr = self._truth()
        f = tr.f_contact
        tau_ext = la.tmatvec(jacobian(self._model, q_meas), f)
        return ObserverOutput(tr.qd, f, tau_ext, q_meas)

    def gains(self) -> dict[str, list[float]]:
        return {}
