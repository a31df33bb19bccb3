"""Cartesian-space quantities of the tool point and the damped inverses that guard the singularity.

With X = FK(q) (m) the joint dynamics become M_c(q) Xdd + H(q, qd) = J^-T tau + F_ext, where
M_c = J^-T M J^-1 (kg) and H = J^-T (C qd + F + G) - M_c J_dot qd (N).
"""

from __future__ import annotations

from wamrt.model import linalg2 as la
from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.linalg2 import Mat2, Vec2
from wamrt.values import Value


def damped_inverse(J: Mat2, damping: float = 0.0) -> Mat2:
    """J^T (J J^T + damping^2 I)^-1; the exact inverse when damping = 0."""
    if damping == 0.0:
        return la.inv(J)
    jt = la.transpose(J)
    jjt = la.matmul(J, jt)
    d2 = damping * damping
    return la.matmul(jt, la.inv((jjt[0] + d2, jjt[1], jjt[2], jjt[3] + d2)))


def adaptive_damping(det_j: float, threshold: float = 0.02, max_damping: float = 0.05) -> float:
    """Damping for ``damped_inverse``: zero while |det J| >= threshold (m^2), growing smoothly to
    ``max_damping`` (m) at the singularity."""
    a = abs(det_j)
    if a >= threshold:
        return 0.0
    r = 1.0 - a / threshold
    return max_damping * r


class CartesianTerms(Value):
    """The Cartesian-space terms at one state (a value class: ``wamrt.values``)."""

    FIELDS = ("M_c", "H", "J_inv", "damping")

    M_c: Mat2
    """Cartesian inertia, kg."""
    H: Vec2
    """Cartesian nonlinear force, N."""
    J_inv: Mat2
    """(Damped) inverse Jacobian."""
    damping: float
    """Damping used in J_inv, m (0 away from the singularity)."""

    def __init__(self, M_c: Mat2, H: Vec2, J_inv: Mat2, damping: float) -> None:
        self.M_c = M_c
        self.H = H
        self.J_inv = J_inv
        self.damping = damping


def cartesian_terms(
    t: DynamicsTerms, friction: bool = True, friction_torque: Vec2 | None = None
) -> CartesianTerms:
    """M_c and H from the joint-space terms; J^-1 damped near the singularity. H includes the joint friction
    (N m) ``friction_torque``, or the terms' own F when None, unless ``friction`` is False."""
    det_j = la.det(t.J)
    lam = adaptive_damping(det_j)
    j_inv = damped_inverse(t.J, lam)
    j_inv_t = la.transpose(j_inv)
    m_c = la.matmul(j_inv_t, la.matmul(t.M, j_inv))
    n = (t.Cqd[0] + t.G[0], t.Cqd[1] + t.G[1])
    if friction:
        fr = t.F if friction_torque is None else friction_torque
        n = (n[0] + fr[0], n[1] + fr[1])
    h = la.sub(la.matvec(j_inv_t, n), la.matvec(m_c, t.Jd_qd))
    return CartesianTerms(m_c, h, j_inv, lam)
