"""Encoder quantisation in motor space, as a real WAM measures: counts = floor(j2mp q CTS / 2 pi) per motor,
mapped back to joint angles with p2jp. Joints 1 and 3 are held at 0 by the fixture, but motors 2 and 3 both
move with planar q1 (WAM J2) through the differential, so their counts couple."""

from __future__ import annotations

from wamrt.model.linalg2 import Vec2
from wamrt.protocol.units import DEFAULT_CTS, Int4, counts_to_joint, joint_to_counts


def planar_counts(q: Vec2, offsets: Int4 = (0, 0, 0, 0), cts: int = DEFAULT_CTS) -> Int4:
    """Motor counts of the four pucks for planar joint angles q (rad), plus per-motor zero offsets."""
    c = joint_to_counts((0.0, q[0], 0.0, q[1]), (cts,) * 4)
    return (c[0] + offsets[0], c[1] + offsets[1], c[2] + offsets[2], c[3] + offsets[3])


def planar_from_counts(counts: Int4, offsets: Int4 = (0, 0, 0, 0), cts: int = DEFAULT_CTS) -> Vec2:
    """Planar joint angles (rad) the host computes from motor counts."""
    c = (counts[0] - offsets[0], counts[1] - offsets[1], counts[2] - offsets[2], counts[3] - offsets[3])
    q4 = counts_to_joint(c, (cts,) * 4)
    return (q4[1], q4[3])


def quantise(q: Vec2, cts: int = DEFAULT_CTS) -> Vec2:
    """The joint angles (rad) a host reads for true angles q: motor-space floor, then p2jp."""
    return planar_from_counts(planar_counts(q, cts=cts), cts=cts)
