"""The gravity fit: two first-moment vectors from holding torques at known poses (pure functions).

Each link's gravity term is g times its first moment (mass times centre of mass, with everything it carries
beyond its joint) seen in its own frame (u, v) of ``wamrt.model.params``; with theta the link's angle from
vertical (q1 for the upper arm, q1 + q2 for the forearm):

    w sin-form:  g m r sin(theta + beta) = w_u cos(theta) + w_v sin(theta),   w = g m (r sin beta, r cos beta)

so that the planar model's gravity is

    G2 = -(w2_u cos(q1 + q2) + w2_v sin(q1 + q2))
    G1 = -(w1_u cos(q1) + w1_v sin(q1)) + G2

``w1`` (N m) is the upper arm's combined term (its own centre of mass and the forearm's mass at the elbow:
the model's g1a/beta1 and g1b/alpha1 together), ``w2`` (N m) the forearm's with any tool. Linear in the
four unknowns; fitted distal to proximal as libbarrett's gravity calibration does (the forearm's vector from
the elbow torques, then the upper arm's from the shoulder torques less the fitted forearm term), each by
ridge least squares.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from wamrt.model.linalg2 import Vec2

RIDGE = 1e-6
"""Ridge weight of both fits (libbarrett's lambda)."""
MIN_SPREAD = 0.05
"""Smallest eigenvalue of a fit's normal matrix per pose (dimensionless: the directions' spread) below which
the poses do not make the vector observable."""


class CalibrationError(ValueError):
    """The poses or torques cannot give a calibration (too few, not spread, not finite)."""


@dataclass(frozen=True, slots=True)
class FirstMoments:
    """The two links' gravity vectors g m r in their link frames (u, v), N m."""

    w1: Vec2
    """Upper arm (shoulder joint), the forearm's mass at the elbow included."""
    w2: Vec2
    """Forearm (elbow joint), with any tool."""


def gravity_from_moments(m: FirstMoments, q: Vec2) -> Vec2:
    """G(q) of the first moments, N m (tau = G holds the arm still), q in rad."""
    phi = q[0] + q[1]
    t2 = -(m.w2[0] * math.cos(phi) + m.w2[1] * math.sin(phi))
    return (-(m.w1[0] * math.cos(q[0]) + m.w1[1] * math.sin(q[0])) + t2, t2)


def _ridge_fit(angles: Sequence[float], torques: Sequence[float], ridge: float, which: str) -> Vec2:
    """w minimising sum (tau_i + w_u cos a_i + w_v sin a_i)^2 + ridge |w|^2."""
    a11 = a12 = a22 = b1 = b2 = 0.0
    for a, t in zip(angles, torques, strict=True):
        c, s = -math.cos(a), -math.sin(a)
        a11 += c * c
        a12 += c * s
        a22 += s * s
        b1 += c * t
        b2 += s * t
    n = len(angles)
    half_tr, d = 0.5 * (a11 + a22), 0.5 * (a11 - a22)
    low = half_tr - math.sqrt(d * d + a12 * a12)
    if low / n < MIN_SPREAD:
        raise CalibrationError(
            f"the poses do not make the {which} observable: its angles span too little "
            f"(smallest normal-matrix eigenvalue per pose {low / n:.3g} < {MIN_SPREAD})"
        )
    a11 += ridge
    a22 += ridge
    det = a11 * a22 - a12 * a12
    return ((a22 * b1 - a12 * b2) / det, (a11 * b2 - a12 * b1) / det)


def fit_first_moments(
    poses: Sequence[Vec2], torques: Sequence[Vec2], ridge: float = RIDGE
) -> tuple[FirstMoments, list[Vec2]]:
    """The first moments fitted to holding torques ``torques[i]`` (N m) measured at ``poses[i]`` (rad), and
    each pose's residual tau - G_fit(q) (N m). Raises CalibrationError for fewer than 3 poses, non-finite
    values or poses that leave a vector unobservable."""
    if len(poses) != len(torques):
        raise CalibrationError(f"{len(poses)} poses but {len(torques)} torques")
    if len(poses) < 3:
        raise CalibrationError(f"at least 3 poses are needed, got {len(poses)}")
    for q, t in zip(poses, torques, strict=True):
        if not all(math.isfinite(v) for v in (*q, *t)):
            raise CalibrationError(f"not finite: pose {q}, torque {t}")
    phis = [q[0] + q[1] for q in poses]
    w2 = _ridge_fit(phis, [t[1] for t in torques], ridge, "forearm's vector (q1 + q2)")
    forearm = [-(w2[0] * math.cos(p) + w2[1] * math.sin(p)) for p in phis]
    rest = [t[0] - f for t, f in zip(torques, forearm, strict=True)]
    w1 = _ridge_fit([q[0] for q in poses], rest, ridge, "upper arm's vector (q1)")
    m = FirstMoments(w1, w2)
    residuals = []
    for q, t in zip(poses, torques, strict=True):
        g = gravity_from_moments(m, q)
        residuals.append((t[0] - g[0], t[1] - g[1]))
    return m, residuals


def moments_of_model(
    g1a: float, beta1: float, g1b: float, alpha1: float, g2: float, beta2: float
) -> FirstMoments:
    """The first moments of a model's gravity coefficients (``PlanarWamModel``: G1's g1a/beta1 and
    g1b/alpha1 terms combined, G2's g2/beta2), N m."""
    return FirstMoments(
        (g1a * math.sin(beta1) + g1b * math.sin(alpha1), g1a * math.cos(beta1) + g1b * math.cos(alpha1)),
        (g2 * math.sin(beta2), g2 * math.cos(beta2)),
    )
