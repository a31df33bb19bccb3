"""Encoder quantisation in motor space, as a real WAM measures: counts = floor(j2mp q CTS / 2 pi + phase)
per motor, mapped back to joint angles with p2jp by the host.

``phase`` (in counts, [0, 1)) is where each motor's count boundaries sit relative to the joint zero: on a
real arm the encoders are zeroed at an arbitrary shaft angle. It matters here because planar q1 (WAM J2)
turns motors 2 and 3 through the differential by equal and opposite angles: with equal phases both motors
would cross a count together and q1 would step by two counts (5.4e-5 rad); with distinct phases each
motor's count moves q1 by one step of 2.72e-5 rad, as the protocol page gives. Joints 1 and 3 are held at 0.
"""

from __future__ import annotations

import math

from wamrt.model.linalg2 import Vec2
from wamrt.protocol.units import DEFAULT_CTS, TWO_PI, Int4, Vec4, counts_to_joint, joint_to_motor

DEFAULT_PHASE: Vec4 = (0.5, 0.1, 0.4, 0.5)
"""Sub-count position of the count boundaries per motor (counts). Motors 2 and 3 sum to 0.5 so that their
count boundaries interleave evenly along q1."""


def motor_counts(
    q4: Vec4,
    offsets: Int4 = (0, 0, 0, 0),
    cts: int = DEFAULT_CTS,
    phase: Vec4 = DEFAULT_PHASE,
) -> Int4:
    """Motor counts of the four pucks for WAM joint angles J1..J4 (rad), plus per-motor zero offsets."""
    m = joint_to_motor(q4)
    k = cts / TWO_PI
    return (
        math.floor(m[0] * k + phase[0]) + offsets[0],
        math.floor(m[1] * k + phase[1]) + offsets[1],
        math.floor(m[2] * k + phase[2]) + offsets[2],
        math.floor(m[3] * k + phase[3]) + offsets[3],
    )


def planar_counts(
    q: Vec2,
    offsets: Int4 = (0, 0, 0, 0),
    cts: int = DEFAULT_CTS,
    phase: Vec4 = DEFAULT_PHASE,
) -> Int4:
    """Motor counts of the four pucks for planar joint angles q (rad) (J1 = J3 = 0, the fixture)."""
    return motor_counts((0.0, q[0], 0.0, q[1]), offsets, cts, phase)


def planar_from_counts(counts: Int4, offsets: Int4 = (0, 0, 0, 0), cts: int = DEFAULT_CTS) -> Vec2:
    """Planar joint angles (rad) the host computes from motor counts."""
    c = (counts[0] - offsets[0], counts[1] - offsets[1], counts[2] - offsets[2], counts[3] - offsets[3])
    q4 = counts_to_joint(c, (cts,) * 4)
    return (q4[1], q4[3])


def quantise(q: Vec2, cts: int = DEFAULT_CTS) -> Vec2:
    """The joint angles (rad) a host reads for true angles q: motor-space floor, then p2jp."""
    return planar_from_counts(planar_counts(q, cts=cts), cts=cts)


JOINT_ENCODER_CPR: Int4 = (1578399, 655360, 655360, 327680)
"""Counts per joint revolution of the optional joint encoders, J1..J4 (libbarrett ``config/wam4.conf``,
``joint_encoder_counts``)."""


def joint_encoder_counts(q4: Vec4) -> Int4:
    """Joint-encoder counts for WAM joint angles J1..J4 (rad), zero at the joint zero."""
    return (
        math.floor(q4[0] * JOINT_ENCODER_CPR[0] / TWO_PI),
        math.floor(q4[1] * JOINT_ENCODER_CPR[1] / TWO_PI),
        math.floor(q4[2] * JOINT_ENCODER_CPR[2] / TWO_PI),
        math.floor(q4[3] * JOINT_ENCODER_CPR[3] / TWO_PI),
    )
