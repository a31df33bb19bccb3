"""The cycle's estimation stage: the observer's update from the measured joints and the torque applied over
the last period, then the nominal model's terms at the estimate (``wamrt.model.dynamics``)."""

from __future__ import annotations

from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.model.dynamics import DynamicsTerms, compute_all_terms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel

_ZERO: Vec2 = (0.0, 0.0)


class Estimator:
    """One arm's observer and the nominal terms (rad, rad/s, N m; forces world x-z, N)."""

    def __init__(self, model: PlanarWamModel, observer: Observer) -> None:
        self.model = model
        self.observer = observer
        self.est = ObserverOutput(_ZERO, _ZERO, _ZERO, _ZERO)
        """The last estimates (zero while the arm is not active)."""
        self._free_motion = observer.free_motion

    def reset(self, q: Vec2, qd: Vec2 = _ZERO) -> None:
        """Restart the observer at q (rad), qd (rad/s), with no disturbance."""
        self.observer.reset(q, qd)

    def rest(self, q: Vec2) -> None:
        """The arm is not active: the observer restarts at q at rest, the estimates are zero."""
        self.observer.reset(q)
        self.est = ObserverOutput(_ZERO, _ZERO, _ZERO, q)

    def update(
        self, q: Vec2, tau: Vec2, dt: float, dtau: Vec2, free_motion: bool
    ) -> tuple[ObserverOutput, DynamicsTerms]:
        """Advance by dt (s) with the measurement q (rad) and the torque tau (N m) applied over the last
        period (``dtau``: the compensator's part); ``free_motion``: the arm is known to be in free space."""
        obs = self.observer
        if free_motion != self._free_motion:  # told when it changes: an attribute set through the protocol
            obs.free_motion = free_motion
            self._free_motion = free_motion
        est = obs.update(q, tau, dt, dtau)
        self.est = est
        terms = obs.cached_terms(self.model, q, est.qd_hat)
        if terms is None:
            terms = compute_all_terms(self.model, q, est.qd_hat)
        return est, terms
