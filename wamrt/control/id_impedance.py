"""Inverse-dynamics impedance control (paper Sec. 5.1, Eq. 40 in its consistent form: docs/design.md).

    a   = X_dd_d - M_d^-1 (B_d (X_d_hat - X_d_d) + K_d (X - X_d) - F_ext_hat)          (m/s^2, world x-z)
    tau = M J^-1 (a - J_d q_d) + C q_d + F_v q_d + F_c sgn(q_d) + G - J^T F_ext_hat + dtau   (N m)

It imposes the same target as the sliding-mode law but without a sliding term, so model and observer errors
go straight into the impedance error. J^-1 is damped near the singularity.
"""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.settings import IdImpedanceSettings
from wamrt.model import linalg2 as la
from wamrt.model.cartesian import adaptive_damping, damped_inverse
from wamrt.model.linalg2 import Vec2


def impedance_acceleration(inp: ControlInput) -> Vec2:
    """The target's commanded tool acceleration a (m/s^2) from the estimates in ``inp``."""
    imp = inp.impedance
    t = inp.terms
    e = la.sub(t.x, inp.ref.x)
    ev = la.sub(la.matvec(t.J, inp.qd), inp.ref.xd)
    bv = la.matvec(imp.B_d, ev)
    ke = la.matvec(imp.K_d, e)
    f = inp.f_ext
    mr = la.matvec(imp.M_d_inv, (bv[0] + ke[0] - f[0], bv[1] + ke[1] - f[1]))
    return (inp.ref.xdd[0] - mr[0], inp.ref.xdd[1] - mr[1])


def joint_space_law(inp: ControlInput, a: Vec2, friction: bool) -> tuple[Vec2, float]:
    """tau = M J^-1 (a - J_d q_d) + C q_d (+ F) + G - J^T F_ext_hat + dtau (N m), and the J^-1 damping (m)."""
    t = inp.terms
    lam = adaptive_damping(la.det(t.J))
    j_inv = damped_inverse(t.J, lam)
    qdd = la.matvec(j_inv, la.sub(a, t.Jd_qd))
    mq = la.matvec(t.M, qdd)
    jf = la.tmatvec(t.J, inp.f_ext)
    tau0 = mq[0] + t.Cqd[0] + t.G[0] - jf[0] + inp.dtau[0]
    tau1 = mq[1] + t.Cqd[1] + t.G[1] - jf[1] + inp.dtau[1]
    if friction:
        tau0 += inp.friction[0]
        tau1 += inp.friction[1]
    return (tau0, tau1), lam


class IdImpedanceController:
    """Inverse-dynamics (feedback-linearising) impedance controller, Eq. (40)."""

    name = "id"
    s: Vec2 = (0.0, 0.0)
    """No sliding variable (``Controller.s``)."""

    def __init__(self, settings: IdImpedanceSettings | None = None) -> None:
        self.settings = settings or IdImpedanceSettings()
        self._damping = 0.0
        self._a: Vec2 = (0.0, 0.0)

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Stateless: nothing to seed."""

    def update(self, inp: ControlInput) -> Vec2:
        a = impedance_acceleration(inp)
        tau, self._damping = joint_space_law(inp, a, self.settings.friction)
        self._a = a
        return tau

    def deactivate(self) -> None:
        """Stateless."""
