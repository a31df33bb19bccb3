"""Unit and transmission conversions of the 4-DOF WAM (joint space <-> motor space <-> puck units).

Frames and units:
- joint angles q (rad) and joint torques tau_j (N m) in WAM joint order J1..J4;
- motor angles m = j2mp q (rad at the motor shaft), motor torques tau_m = j2mt tau_j (N m at the motor);
- encoder counts = floor(m * CTS / 2 pi) per motor; puck torque units = IPNM * tau_m.

The transmission (``j2mp``) is libbarrett's ``config/wam4.conf`` (docs/real-wam.md, "The protocol in brief");
motors 2 and 3 drive joints 2 and 3 through a differential.
"""

from __future__ import annotations

import math

Vec4 = tuple[float, float, float, float]
Int4 = tuple[int, int, int, int]
Mat4 = tuple[Vec4, Vec4, Vec4, Vec4]

DIFF_RATIO = 28.25
DIFF_MIX = 16.8155

J2MP: Mat4 = (
    (-42.0, 0.0, 0.0, 0.0),
    (0.0, DIFF_RATIO, -DIFF_MIX, 0.0),
    (0.0, -DIFF_RATIO, -DIFF_MIX, 0.0),
    (0.0, 0.0, 0.0, -18.0),
)
"""Joint angle -> motor angle (rad/rad)."""

# Closed-form inverse of J2MP (block structure: two scalars and one 2x2 differential block).
_DIFF_DET = -2.0 * DIFF_RATIO * DIFF_MIX
P2JP: Mat4 = (
    (-1.0 / 42.0, 0.0, 0.0, 0.0),
    (0.0, -DIFF_MIX / _DIFF_DET, DIFF_MIX / _DIFF_DET, 0.0),
    (0.0, DIFF_RATIO / _DIFF_DET, DIFF_RATIO / _DIFF_DET, 0.0),
    (0.0, 0.0, 0.0, -1.0 / 18.0),
)
"""Motor angle -> joint angle (rad/rad), the inverse of J2MP."""

J2MT: Mat4 = (
    (P2JP[0][0], P2JP[1][0], P2JP[2][0], P2JP[3][0]),
    (P2JP[0][1], P2JP[1][1], P2JP[2][1], P2JP[3][1]),
    (P2JP[0][2], P2JP[1][2], P2JP[2][2], P2JP[3][2]),
    (P2JP[0][3], P2JP[1][3], P2JP[2][3], P2JP[3][3]),
)
"""Joint torque -> motor torque (N m / N m): (j2mp^-1)^T, so that power is conserved."""

DEFAULT_CTS = 4096
"""Encoder counts per motor revolution (magnetic encoders)."""
DEFAULT_IPNM = 2700.0
"""Puck torque units per motor N m (nominal; real pucks are calibrated individually)."""
DEFAULT_MT: Int4 = (4860, 4860, 4860, 4320)
"""Default per-puck torque clamp MT (puck units)."""
TWO_PI = 2.0 * math.pi


def mat4_vec(a: Mat4, v: Vec4) -> Vec4:
    """Matrix-vector product of a 4x4 row-major matrix and a 4-vector."""
    return (
        a[0][0] * v[0] + a[0][1] * v[1] + a[0][2] * v[2] + a[0][3] * v[3],
        a[1][0] * v[0] + a[1][1] * v[1] + a[1][2] * v[2] + a[1][3] * v[3],
        a[2][0] * v[0] + a[2][1] * v[1] + a[2][2] * v[2] + a[2][3] * v[3],
        a[3][0] * v[0] + a[3][1] * v[1] + a[3][2] * v[2] + a[3][3] * v[3],
    )


def joint_to_motor(q: Vec4) -> Vec4:
    """Joint angles (rad) -> motor angles (rad)."""
    return mat4_vec(J2MP, q)


def motor_to_joint(m: Vec4) -> Vec4:
    """Motor angles (rad) -> joint angles (rad)."""
    return mat4_vec(P2JP, m)


def motor_angle_to_counts(m: float, cts: int = DEFAULT_CTS) -> int:
    """Motor angle (rad) -> encoder counts, floored as libbarrett defines positions."""
    return math.floor(m * cts / TWO_PI)


def counts_to_motor_angle(counts: int, cts: int = DEFAULT_CTS) -> float:
    """Encoder counts -> motor angle (rad)."""
    return counts * TWO_PI / cts


def joint_to_counts(q: Vec4, cts: tuple[int, int, int, int] = (DEFAULT_CTS,) * 4) -> Int4:
    """Joint angles (rad) -> motor encoder counts (the quantisation a real WAM applies)."""
    m = joint_to_motor(q)
    return (
        motor_angle_to_counts(m[0], cts[0]),
        motor_angle_to_counts(m[1], cts[1]),
        motor_angle_to_counts(m[2], cts[2]),
        motor_angle_to_counts(m[3], cts[3]),
    )


def counts_to_joint(counts: Int4, cts: tuple[int, int, int, int] = (DEFAULT_CTS,) * 4) -> Vec4:
    """Motor encoder counts -> joint angles (rad)."""
    m = (
        counts_to_motor_angle(counts[0], cts[0]),
        counts_to_motor_angle(counts[1], cts[1]),
        counts_to_motor_angle(counts[2], cts[2]),
        counts_to_motor_angle(counts[3], cts[3]),
    )
    return motor_to_joint(m)


def joint_torque_to_motor(tau_j: Vec4) -> Vec4:
    """Joint torques (N m) -> motor torques (N m)."""
    return mat4_vec(J2MT, tau_j)


def motor_torque_to_joint(tau_m: Vec4) -> Vec4:
    """Motor torques (N m) -> joint torques (N m): tau_j = j2mp^T tau_m."""
    return (
        J2MP[0][0] * tau_m[0] + J2MP[1][0] * tau_m[1] + J2MP[2][0] * tau_m[2] + J2MP[3][0] * tau_m[3],
        J2MP[0][1] * tau_m[0] + J2MP[1][1] * tau_m[1] + J2MP[2][1] * tau_m[2] + J2MP[3][1] * tau_m[3],
        J2MP[0][2] * tau_m[0] + J2MP[1][2] * tau_m[1] + J2MP[2][2] * tau_m[2] + J2MP[3][2] * tau_m[3],
        J2MP[0][3] * tau_m[0] + J2MP[1][3] * tau_m[1] + J2MP[2][3] * tau_m[2] + J2MP[3][3] * tau_m[3],
    )


def joint_torque_to_puck(tau_j: Vec4, ipnm: Vec4 = (DEFAULT_IPNM,) * 4) -> Int4:
    """Joint torques (N m) -> puck torque units, floored (before saturation and packing)."""
    tm = joint_torque_to_motor(tau_j)
    return (
        math.floor(tm[0] * ipnm[0]),
        math.floor(tm[1] * ipnm[1]),
        math.floor(tm[2] * ipnm[2]),
        math.floor(tm[3] * ipnm[3]),
    )


def puck_to_joint_torque(units: Int4, ipnm: Vec4 = (DEFAULT_IPNM,) * 4) -> Vec4:
    """Puck torque units -> joint torques (N m)."""
    tm = (units[0] / ipnm[0], units[1] / ipnm[1], units[2] / ipnm[2], units[3] / ipnm[3])
    return motor_torque_to_joint(tm)


def applied_joint_torques(tau_j: Vec4, ipnm: Vec4, mt: Int4) -> Vec4:
    """The joint torques (N m) the motor pucks apply for a host's command ``tau_j`` (N m): j2mt x IPNM
    floored to puck units (``joint_torque_to_puck``), clamped to each puck's MT (which lies within the packed
    frame's +-8191), then the pucks' units / IPNM through j2mp^T (``puck_to_joint_torque``)."""
    u = joint_torque_to_puck(tau_j, ipnm)
    a = (
        max(-mt[0], min(mt[0], u[0])),
        max(-mt[1], min(mt[1], u[1])),
        max(-mt[2], min(mt[2], u[2])),
        max(-mt[3], min(mt[3], u[3])),
    )
    return puck_to_joint_torque(a, ipnm)
