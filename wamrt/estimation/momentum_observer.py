"""De Luca's generalized-momentum observer (GMO) of the external joint torque, on the nominal model.

With p = M(q) qd (N m s) and M qdd + C qd + F(qd) + G = tau + tau_ext, p' = tau + dtau + C^T qd - F - G +
tau_ext (using Mdot = C + C^T). The residual obeys r' = K_O (tau_ext - r):

    r = K_O (p - p(0) - integral (tau + dtau + C^T qd - F - G + r) dt)

Discretised exactly for the first-order filter (zero-order hold over the control period h):

    raw_k = (p_k - p_(k-1)) / h - beta_(k-1),    beta = tau + dtau + C^T qd - F - G at (q_(k-1), qd_(k-1))
    r_k   = r_(k-1) + (1 - exp(-K_O h)) (raw_k - r_(k-1))

so a torque step gives r = tau_ext (1 - exp(-K_O t)). The joint rate comes from the finite-difference
baseline (``velocity = "fd"``) or the HOSM observer (``"hosm"``). F_ext_hat = J^-T r (N, world x-z, force
on the tool), J^-1 damped near the singularity. K_O in 1/s, per joint.
"""

from __future__ import annotations

import math

from wamrt.estimation.base import Observer, ObserverOutput
from wamrt.estimation.neutral import NeutralMembers
from wamrt.estimation.settings import GmoSettings
from wamrt.model.cartesian import adaptive_damping, damped_inverse
from wamrt.model.dynamics import compute_all_terms, coriolis_matrix
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


class MomentumObserver(NeutralMembers):
    """Generalized-momentum residual r (N m) and F_ext_hat = J^-T r (implements ``Observer``)."""

    name = "gmo"

    def __init__(
        self, model: PlanarWamModel, velocity: Observer, settings: GmoSettings | None = None
    ) -> None:
        s = settings or GmoSettings()
        self.model = model
        self.settings = s
        self.velocity = velocity
        self._h = -1.0
        self._a: Vec2 = (0.0, 0.0)
        self.reset((0.0, 0.0))

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        self.velocity.reset(q, qd)
        self.r: Vec2 = (0.0, 0.0)
        self._terms(q, qd)
        self._out = self._output(q, qd)

    def _terms(self, q: Vec2, qd: Vec2) -> None:
        """Cache p, C^T qd - F - G and the damped J^-1 at (q, qd)."""
        t = compute_all_terms(self.model, q, qd)
        M = t.M
        self._p = (M[0] * qd[0] + M[1] * qd[1], M[2] * qd[0] + M[3] * qd[1])
        C = coriolis_matrix(self.model, q, qd)
        self._beta = (
            C[0] * qd[0] + C[2] * qd[1] - t.F[0] - t.G[0],
            C[1] * qd[0] + C[3] * qd[1] - t.F[1] - t.G[1],
        )
        J = t.J
        s = self.settings
        lam = adaptive_damping(J[0] * J[3] - J[1] * J[2], s.singular_threshold, s.max_damping)
        self._ji = damped_inverse(J, lam)

    def _output(self, q: Vec2, qd: Vec2) -> ObserverOutput:
        ji, r = self._ji, self.r
        f = (ji[0] * r[0] + ji[2] * r[1], ji[1] * r[0] + ji[3] * r[1])
        return ObserverOutput(qd, f, r, q)

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        """Advance by dt (s) to q_meas (rad); tau, dtau (N m) were applied over dt."""
        if dt != self._h:
            k = self.settings.K_O
            self._a = (1.0 - math.exp(-k[0] * dt), 1.0 - math.exp(-k[1] * dt))
            self._h = dt
        qd = self.velocity.update(q_meas, tau, dt, dtau).qd_hat
        p0, b0 = self._p, self._beta
        if self.settings.use_compensator:
            b = (b0[0] + tau[0] + dtau[0], b0[1] + tau[1] + dtau[1])
        else:
            b = (b0[0] + tau[0], b0[1] + tau[1])
        self._terms(q_meas, qd)
        p = self._p
        a, r = self._a, self.r
        raw0 = (p[0] - p0[0]) / dt - b[0]
        raw1 = (p[1] - p0[1]) / dt - b[1]
        self.r = (r[0] + a[0] * (raw0 - r[0]), r[1] + a[1] * (raw1 - r[1]))
        self._out = self._output(q_meas, qd)
        return self._out

    @property
    def output(self) -> ObserverOutput:
        return self._out

    def gains(self) -> dict[str, list[float]]:
        return {"K_O": list(self.settings.K_O)}
