"""Inverse kinematics of the planar WAM tool point: closed form per elbow branch, refined by damped
least squares (Levenberg-Marquardt), which also degrades gracefully for unreachable targets."""

from __future__ import annotations

import math

from wamrt.model import linalg2 as la
from wamrt.model.kinematics import forward_kinematics, jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


def analytic_ik(model: PlanarWamModel, x: Vec2, elbow_positive: bool = True) -> Vec2:
    """Closed-form joint angles (rad) reaching tool point ``x`` (m); the reach is clamped to the workspace.

    ``elbow_positive`` selects q2 > q2_singular (the branch the paper's trajectory uses).
    """
    l1, l2 = model.l1, model.l2
    d2 = x[0] * x[0] + x[1] * x[1]
    c = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    c = max(-1.0, min(1.0, c))
    # gamma = angle between link vectors = (q2 + alpha2) - alpha1
    gamma = math.acos(c) if elbow_positive else -math.acos(c)
    q2 = gamma + model.alpha1 - model.alpha2
    # Tool direction: x = l1 sin(a) + l2 sin(a + gamma), with a = q1 + alpha1 (angles from vertical).
    k1 = l1 + l2 * math.cos(gamma)
    k2 = l2 * math.sin(gamma)
    a = math.atan2(x[0], x[1]) - math.atan2(k2, k1)
    return (a - model.alpha1, q2)


def damped_ik(
    model: PlanarWamModel,
    x: Vec2,
    q0: Vec2,
    damping: float = 1e-3,
    tol: float = 1e-10,
    max_iter: int = 50,
) -> tuple[Vec2, float]:
    """Damped least-squares IK from the seed ``q0`` (rad). Returns (q, residual norm in m)."""
    q = q0
    err = la.sub(x, forward_kinematics(model, q))
    d2 = damping * damping
    for _ in range(max_iter):
        if la.norm(err) < tol:
            break
        j = jacobian(model, q)
        jt = la.transpose(j)
        jjt = la.matmul(j, jt)
        step = la.matvec(jt, la.solve((jjt[0] + d2, jjt[1], jjt[2], jjt[3] + d2), err))
        q = la.add(q, step)
        err = la.sub(x, forward_kinematics(model, q))
    return q, la.norm(err)


def inverse_kinematics(model: PlanarWamModel, x: Vec2, elbow_positive: bool = True) -> Vec2:
    """Joint angles (rad) for tool point ``x`` (m) on the chosen elbow branch."""
    q, _ = damped_ik(model, x, analytic_ik(model, x, elbow_positive))
    return q
