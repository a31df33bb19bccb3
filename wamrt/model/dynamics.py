"""Joint-space rigid-body dynamics of the planar WAM, Eq. (1) of the paper (viscous term on qd):

    M(q) qdd + C(q, qd) qd + F_v qd + F_c sgn(qd) + G(q) = tau + J(q)^T F_ext

with the Coulomb term optionally widened to a Stribeck curve, F_c -> F_c + (F_s - F_c) exp(-(qd/v_s)^2),
when the parameter set has F_s > F_c and v_s > 0 (identified sets; ``PlanarWamParams.stribeck``).

Units: q rad, qd rad/s, qdd rad/s^2, tau N m, F_ext N (force the environment exerts on the tool point).
"""

from __future__ import annotations

import math

from wamrt.model.linalg2 import Mat2, Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.values import Value


def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


def mass_matrix(model: PlanarWamModel, q: Vec2) -> Mat2:
    """Joint-space inertia M(q), kg m^2 (symmetric, positive definite)."""
    bc = model.b * math.cos(q[1] + model.delta)
    p = model.params
    m12 = model.c + bc
    return (model.a + 2.0 * bc + p.rotor1, m12, m12, model.c + p.rotor2)


def mass_matrix_dot(model: PlanarWamModel, q: Vec2, qd: Vec2) -> Mat2:
    """dM/dt along (q, qd)."""
    bs = -model.b * math.sin(q[1] + model.delta) * qd[1]
    return (2.0 * bs, bs, bs, 0.0)


def coriolis_matrix(model: PlanarWamModel, q: Vec2, qd: Vec2) -> Mat2:
    """Coriolis/centrifugal matrix C(q, qd) from Christoffel symbols (so that dM/dt - 2C is skew)."""
    bs = model.b * math.sin(q[1] + model.delta)
    return (-bs * qd[1], -bs * (qd[0] + qd[1]), bs * qd[0], 0.0)


def coriolis_vector(model: PlanarWamModel, q: Vec2, qd: Vec2) -> Vec2:
    """C(q, qd) qd, N m."""
    bs = model.b * math.sin(q[1] + model.delta)
    return (-bs * qd[1] * (2.0 * qd[0] + qd[1]), bs * qd[0] * qd[0])


def gravity_torque(model: PlanarWamModel, q: Vec2) -> Vec2:
    """G(q), N m (the torque gravity demands; tau = G holds the arm still)."""
    t2 = model.g2 * math.sin(q[0] + q[1] + model.beta2)
    return (
        -(model.g1a * math.sin(q[0] + model.beta1) + model.g1b * math.sin(q[0] + model.alpha1) + t2),
        -t2,
    )


def coulomb_bound(model: PlanarWamModel, i: int, v: float) -> float:
    """Magnitude of the nominal dry friction of joint i at rate v (rad/s), N m: F_c, or the Stribeck curve
    F_c + (F_s - F_c) exp(-(v/v_s)^2) when the parameter set has one (F_s at rest)."""
    p = model.params
    if i == 0:
        fc, ex, vs = p.fc1, p.fs1 - p.fc1, p.vs1
    else:
        fc, ex, vs = p.fc2, p.fs2 - p.fc2, p.vs2
    if ex > 0.0 and vs > 0.0:
        u = v / vs
        return fc + ex * math.exp(-u * u)
    return fc


def friction_torque(model: PlanarWamModel, qd: Vec2) -> Vec2:
    """Nominal friction F_v qd + F_dry(qd) sgn(qd), N m (sgn(0) = 0; F_dry = F_c or the Stribeck curve)."""
    p = model.params
    return (
        p.fv1 * qd[0] + coulomb_bound(model, 0, qd[0]) * _sign(qd[0]),
        p.fv2 * qd[1] + coulomb_bound(model, 1, qd[1]) * _sign(qd[1]),
    )


def slewed_sign(previous: float, v: float, max_step: float) -> float:
    """sgn(v) approached from ``previous`` by at most ``max_step`` (both in [-1, 1])."""
    target = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    d = target - previous
    if d > max_step:
        return previous + max_step
    if d < -max_step:
        return previous - max_step
    return target


def friction_with_sign(model: PlanarWamModel, qd: Vec2, sign: Vec2) -> Vec2:
    """Nominal friction F_v qd + F_dry(qd) sign, N m, with the dry part's direction ``sign`` (per joint, in
    [-1, 1]) given instead of sgn(qd) (``ControlPipeline``: sgn(qd) slew-limited)."""
    p = model.params
    return (
        p.fv1 * qd[0] + coulomb_bound(model, 0, qd[0]) * sign[0],
        p.fv2 * qd[1] + coulomb_bound(model, 1, qd[1]) * sign[1],
    )


def friction_along(model: PlanarWamModel, qd: Vec2, w: Vec2, band: float) -> Vec2:
    """Friction compensation along an intended motion, N m: F_v qd + F_c sat(w / band) per joint, with w the
    intended joint rate (rad/s), qd the estimated one and ``band`` > 0 (rad/s).

    The Coulomb part only, not the Stribeck peak: a joint at rest (or creeping) whose compensation stays
    within +-F_c is held by its stiction without a torque the HOSM observer's friction set (half-width F_c)
    cannot explain, i.e. without a phantom external force; the tracking law supplies the rest of the
    breakaway torque, F_s - F_c (0.32 / 0.41 N m), from a small error. Continuous in time when w is."""
    p = model.params
    u0 = w[0] / band
    u1 = w[1] / band
    u0 = 1.0 if u0 > 1.0 else (-1.0 if u0 < -1.0 else u0)
    u1 = 1.0 if u1 > 1.0 else (-1.0 if u1 < -1.0 else u1)
    return (p.fv1 * qd[0] + p.fc1 * u0, p.fv2 * qd[1] + p.fc2 * u1)


def nonlinear_effects(model: PlanarWamModel, q: Vec2, qd: Vec2, friction: bool = True) -> Vec2:
    """n(q, qd) = C qd + G (+ friction), N m."""
    cv = coriolis_vector(model, q, qd)
    g = gravity_torque(model, q)
    if not friction:
        return (cv[0] + g[0], cv[1] + g[1])
    f = friction_torque(model, qd)
    return (cv[0] + g[0] + f[0], cv[1] + g[1] + f[1])


def inverse_dynamics(model: PlanarWamModel, q: Vec2, qd: Vec2, qdd: Vec2, friction: bool = True) -> Vec2:
    """tau = M qdd + C qd (+ F_v qd + F_c sgn qd) + G with F_ext = 0, N m."""
    m = mass_matrix(model, q)
    n = nonlinear_effects(model, q, qd, friction)
    return (m[0] * qdd[0] + m[1] * qdd[1] + n[0], m[2] * qdd[0] + m[3] * qdd[1] + n[1])


def forward_dynamics(
    model: PlanarWamModel, q: Vec2, qd: Vec2, tau: Vec2, friction: bool = True, tau_ext: Vec2 = (0.0, 0.0)
) -> Vec2:
    """qdd = M^-1 (tau + tau_ext - n(q, qd)), rad/s^2. ``tau_ext`` is J^T F_ext."""
    m = mass_matrix(model, q)
    n = nonlinear_effects(model, q, qd, friction)
    r0 = tau[0] + tau_ext[0] - n[0]
    r1 = tau[1] + tau_ext[1] - n[1]
    d = m[0] * m[3] - m[1] * m[2]
    return ((m[3] * r0 - m[1] * r1) / d, (m[0] * r1 - m[2] * r0) / d)


class DynamicsTerms(Value):
    """Everything a controller or observer needs at one state, computed with shared trigonometry (a value
    class: ``wamrt.values``; built several times per control cycle)."""

    FIELDS = ("x", "J", "Jd_qd", "M", "Cqd", "G", "F")

    x: Vec2
    """Tool point, m."""
    J: Mat2
    Jd_qd: Vec2
    """J_dot qd, m/s^2."""
    M: Mat2
    Cqd: Vec2
    """C qd, N m."""
    G: Vec2
    F: Vec2
    """Nominal friction, N m."""

    def __init__(self, x: Vec2, J: Mat2, Jd_qd: Vec2, M: Mat2, Cqd: Vec2, G: Vec2, F: Vec2) -> None:
        self.x = x
        self.J = J
        self.Jd_qd = Jd_qd
        self.M = M
        self.Cqd = Cqd
        self.G = G
        self.F = F


def compute_all_terms(model: PlanarWamModel, q: Vec2, qd: Vec2) -> DynamicsTerms:
    """FK, J, J_dot qd, M, C qd, G and friction in one pass (the controller's per-cycle call)."""
    p = model.params
    a = q[0] + model.alpha1
    phi = q[0] + q[1]
    b = phi + model.alpha2
    sa, ca = math.sin(a), math.cos(a)
    sb, cb = math.sin(b), math.cos(b)
    l1, l2 = model.l1, model.l2
    x = (l1 * sa + l2 * sb, l1 * ca + l2 * cb)
    J = (l1 * ca + l2 * cb, l2 * cb, -l1 * sa - l2 * sb, -l2 * sb)
    phid = qd[0] + qd[1]
    # Jd qd = -(l1 (sa, ca) qd1^2 + l2 (sb, cb) phid^2)
    k1 = l1 * qd[0] * qd[0]
    k2 = l2 * phid * phid
    jdqd = (-(k1 * sa + k2 * sb), -(k1 * ca + k2 * cb))
    c2 = q[1] + model.delta
    bc = model.b * math.cos(c2)
    bs = model.b * math.sin(c2)
    m12 = model.c + bc
    M = (model.a + 2.0 * bc + p.rotor1, m12, m12, model.c + p.rotor2)
    cqd = (-bs * qd[1] * (2.0 * qd[0] + qd[1]), bs * qd[0] * qd[0])
    t2 = model.g2 * math.sin(phi + model.beta2)
    G = (-(model.g1a * math.sin(q[0] + model.beta1) + model.g1b * sa + t2), -t2)
    if model.stribeck:
        F = friction_torque(model, qd)
    else:
        F = (p.fv1 * qd[0] + p.fc1 * _sign(qd[0]), p.fv2 * qd[1] + p.fc2 * _sign(qd[1]))
    return DynamicsTerms(x, J, jdqd, M, cqd, G, F)
