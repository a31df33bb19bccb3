"""Plain-float 2-vector and 2x2-matrix algebra for the hot path.

numpy costs about 1 us per call on 2x2 data; these tuples cost a few hundred nanoseconds. A ``Mat2`` is
row-major ``(a11, a12, a21, a22)``.
"""

from __future__ import annotations

import math

Vec2 = tuple[float, float]
Mat2 = tuple[float, float, float, float]

ZERO2: Vec2 = (0.0, 0.0)
EYE2: Mat2 = (1.0, 0.0, 0.0, 1.0)


def add(a: Vec2, b: Vec2) -> Vec2:
    return (a[0] + b[0], a[1] + b[1])


def sub(a: Vec2, b: Vec2) -> Vec2:
    return (a[0] - b[0], a[1] - b[1])


def scale(k: float, a: Vec2) -> Vec2:
    return (k * a[0], k * a[1])


def dot(a: Vec2, b: Vec2) -> float:
    return a[0] * b[0] + a[1] * b[1]


def norm(a: Vec2) -> float:
    return math.hypot(a[0], a[1])


def diag(d: Vec2) -> Mat2:
    return (d[0], 0.0, 0.0, d[1])


def matvec(m: Mat2, v: Vec2) -> Vec2:
    return (m[0] * v[0] + m[1] * v[1], m[2] * v[0] + m[3] * v[1])


def tmatvec(m: Mat2, v: Vec2) -> Vec2:
    """m^T v."""
    return (m[0] * v[0] + m[2] * v[1], m[1] * v[0] + m[3] * v[1])


def matmul(a: Mat2, b: Mat2) -> Mat2:
    return (
        a[0] * b[0] + a[1] * b[2],
        a[0] * b[1] + a[1] * b[3],
        a[2] * b[0] + a[3] * b[2],
        a[2] * b[1] + a[3] * b[3],
    )


def transpose(m: Mat2) -> Mat2:
    return (m[0], m[2], m[1], m[3])


def det(m: Mat2) -> float:
    return m[0] * m[3] - m[1] * m[2]


def inv(m: Mat2) -> Mat2:
    """Inverse of a 2x2 matrix; raises ZeroDivisionError when singular."""
    d = m[0] * m[3] - m[1] * m[2]
    if d == 0.0:
        raise ZeroDivisionError("singular 2x2 matrix")
    k = 1.0 / d
    return (m[3] * k, -m[1] * k, -m[2] * k, m[0] * k)


def solve(m: Mat2, b: Vec2) -> Vec2:
    """Solve m x = b (Cramer's rule)."""
    d = m[0] * m[3] - m[1] * m[2]
    if d == 0.0:
        raise ZeroDivisionError("singular 2x2 matrix")
    return ((m[3] * b[0] - m[1] * b[1]) / d, (m[0] * b[1] - m[2] * b[0]) / d)


def madd(a: Mat2, b: Mat2) -> Mat2:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


def mscale(k: float, a: Mat2) -> Mat2:
    return (k * a[0], k * a[1], k * a[2], k * a[3])


def is_finite2(a: Vec2) -> bool:
    return math.isfinite(a[0]) and math.isfinite(a[1])
