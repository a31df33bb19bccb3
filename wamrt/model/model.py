"""The planar WAM model: constants derived once from a parameter set (Pinocchio's "model").

Every vector fixed in a link frame, (u, v), is stored as a length and an angle offset from the link axis, so
that in the world frame R(theta) (u, v) = r (sin(theta + beta), cos(theta + beta)) with theta measured from
vertical toward +x. Algorithms in ``kinematics``, ``dynamics`` and ``cartesian`` are pure functions of a
``PlanarWamModel`` and the state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wamrt.model.params import PlanarWamParams


@dataclass(frozen=True, slots=True)
class PlanarWamModel:
    """Derived constants of a planar WAM parameter set. Lengths m, masses kg, inertias kg m^2, angles rad."""

    params: PlanarWamParams
    l1: float
    """Shoulder -> elbow axis length."""
    alpha1: float
    """Angle offset of the shoulder -> elbow vector from the upper-arm axis."""
    l2: float
    """Elbow axis -> tool point length."""
    alpha2: float
    r1: float
    """Shoulder -> upper-arm COM."""
    beta1: float
    r2: float
    """Elbow axis -> forearm COM."""
    beta2: float
    # Inertia coefficients: M11 = a + 2 b cos(q2 + d), M12 = c + b cos(q2 + d), M22 = c.
    a: float
    b: float
    c: float
    delta: float
    g1a: float
    """Gravity coefficients: G1 = -(g1a sin(q1 + beta1) + g1b sin(q1 + alpha1) + g2 sin(q1 + q2 + beta2))."""
    g1b: float
    g2: float
    q2_singular: float
    """Elbow angle at which the forearm is aligned with the upper arm (det J = 0), rad."""
    stribeck: bool = False
    """The parameter set has a Stribeck term on either joint (``PlanarWamParams.stribeck``)."""

    @classmethod
    def from_params(cls, p: PlanarWamParams) -> PlanarWamModel:
        l1 = math.hypot(p.a1u, p.a1v)
        alpha1 = math.atan2(p.a1u, p.a1v)
        l2 = math.hypot(p.a2u, p.a2v)
        alpha2 = math.atan2(p.a2u, p.a2v)
        r1 = math.hypot(p.c1u, p.c1v)
        beta1 = math.atan2(p.c1u, p.c1v)
        r2 = math.hypot(p.c2u, p.c2v)
        beta2 = math.atan2(p.c2u, p.c2v)
        c = p.I2 + p.m2 * r2 * r2
        b = p.m2 * l1 * r2
        a = p.I1 + p.m1 * r1 * r1 + p.I2 + p.m2 * (l1 * l1 + r2 * r2)
        g = p.gravity
        return cls(
            params=p,
            l1=l1,
            alpha1=alpha1,
            l2=l2,
            alpha2=alpha2,
            r1=r1,
            beta1=beta1,
            r2=r2,
            beta2=beta2,
            a=a,
            b=b,
            c=c,
            delta=beta2 - alpha1,
            g1a=g * p.m1 * r1,
            g1b=g * p.m2 * l1,
            g2=g * p.m2 * r2,
            q2_singular=alpha1 - alpha2,
            stribeck=any(e > 0.0 for e in p.stribeck[0]),
        )
