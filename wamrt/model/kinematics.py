"""Forward kinematics, Jacobian and its time derivative of the planar WAM tool point.

World frame: x forward, z up; joint angles q = (q1, q2) in rad, q = 0 straight up, positive toward +x.
Positions in m, velocities in m/s; J maps joint rates (rad/s) to tool velocity (m/s).
"""

from __future__ import annotations

import math

from wamrt.model.linalg2 import Mat2, Vec2
from wamrt.model.model import PlanarWamModel


def forward_kinematics(model: PlanarWamModel, q: Vec2) -> Vec2:
    """Tool point (x, z) in m."""
    a = q[0] + model.alpha1
    b = q[0] + q[1] + model.alpha2
    return (
        model.l1 * math.sin(a) + model.l2 * math.sin(b),
        model.l1 * math.cos(a) + model.l2 * math.cos(b),
    )


def elbow_position(model: PlanarWamModel, q: Vec2) -> Vec2:
    """Elbow axis (x, z) in m."""
    a = q[0] + model.alpha1
    return (model.l1 * math.sin(a), model.l1 * math.cos(a))


def jacobian(model: PlanarWamModel, q: Vec2) -> Mat2:
    """Tool-point Jacobian d(x, z)/dq, row-major."""
    a = q[0] + model.alpha1
    b = q[0] + q[1] + model.alpha2
    l1ca = model.l1 * math.cos(a)
    l1sa = model.l1 * math.sin(a)
    l2cb = model.l2 * math.cos(b)
    l2sb = model.l2 * math.sin(b)
    return (l1ca + l2cb, l2cb, -l1sa - l2sb, -l2sb)


def jacobian_dot(model: PlanarWamModel, q: Vec2, qd: Vec2) -> Mat2:
    """Time derivative of the Jacobian along (q, qd)."""
    a = q[0] + model.alpha1
    b = q[0] + q[1] + model.alpha2
    bd = qd[0] + qd[1]
    l1ca = model.l1 * math.cos(a) * qd[0]
    l1sa = model.l1 * math.sin(a) * qd[0]
    l2cb = model.l2 * math.cos(b) * bd
    l2sb = model.l2 * math.sin(b) * bd
    return (-l1sa - l2sb, -l2sb, -l1ca - l2cb, -l2cb)


def tool_velocity(model: PlanarWamModel, q: Vec2, qd: Vec2) -> Vec2:
    """Tool-point velocity (m/s)."""
    j = jacobian(model, q)
    return (j[0] * qd[0] + j[1] * qd[1], j[2] * qd[0] + j[3] * qd[1])


def jacobian_det(model: PlanarWamModel, q: Vec2) -> float:
    """det J = l1 l2 sin(q2_singular - q2); zero when the forearm aligns with the upper arm."""
    return model.l1 * model.l2 * math.sin(model.q2_singular - q[1])
