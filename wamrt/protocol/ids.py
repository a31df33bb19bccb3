"""CAN identifiers of the WAM puck protocol (11-bit standard ids).

Layout (docs/real-wam.md, "The protocol in brief"): ``ID = G<<10 | FROM<<5 | TO`` where G is the
group flag, FROM the sender node (host = 0) and TO a node id, or a group number when G = 1.
"""

from __future__ import annotations

from typing import NamedTuple

from wamrt.protocol.errors import BadIdError

GROUP_FLAG = 0x400
FROM_MASK = 0x3E0
TO_MASK = 0x01F
NODE_ID_WIDTH = 5
MAX_ID = 0x7FF

# Nodes
HOST = 0
MOTOR_NODES: tuple[int, int, int, int] = (1, 2, 3, 4)
"""Motor pucks of the 4-DOF WAM, in joint order (WAM J1..J4)."""
SAFETY = 10
"""The safety module ("safety puck")."""
ARM_NODES: frozenset[int] = frozenset((*MOTOR_NODES, SAFETY))
MIN_NODE = 1
MAX_NODE = 31

# Groups
GROUP_ALL_ACTUATORS = 0
"""Everything but the safety puck."""
GROUP_TORQUE_LOWER = 1
"""Packed torques for pucks 1-4."""
GROUP_TORQUE_UPPER = 2
"""Packed torques for wrist pucks 5-7 (unused on a 4-DOF arm)."""
GROUP_POSITION = 3
"""Pucks send position replies (GET P) to this group."""
GROUP_WAM = 4
"""Property group of all arm pucks: per-cycle GET P, MODE = IDLE."""
GROUP_PROPERTY = 6
"""Pucks send ordinary property replies to this group."""

MOTOR_GROUPS: frozenset[int] = frozenset((GROUP_ALL_ACTUATORS, GROUP_TORQUE_LOWER, GROUP_WAM))
"""Groups of motor pucks 1-4 (GRPA, GRPB, GRPC)."""
SAFETY_GROUPS: frozenset[int] = frozenset((GROUP_TORQUE_LOWER, GROUP_TORQUE_UPPER, GROUP_POSITION))
"""Groups of the safety puck: it hears the torques and the position replies."""


class ParsedId(NamedTuple):
    """A decoded arbitration id."""

    group: bool
    """True if ``to`` is a group number."""
    from_node: int
    to: int


def make_id(group_flag: bool, from_node: int, to: int) -> int:
    """Build an 11-bit arbitration id from the group flag, the sender node and the destination."""
    if not 0 <= from_node <= MAX_NODE or not 0 <= to <= MAX_NODE:
        raise BadIdError(f"node/group out of range: from={from_node} to={to}")
    return (GROUP_FLAG if group_flag else 0) | (from_node << NODE_ID_WIDTH) | to


def parse_id(arb_id: int) -> ParsedId:
    """Split an 11-bit arbitration id into (group flag, sender node, destination node or group)."""
    if not 0 <= arb_id <= MAX_ID:
        raise BadIdError(f"not an 11-bit id: {arb_id:#x}")
    return ParsedId(bool(arb_id & GROUP_FLAG), (arb_id & FROM_MASK) >> NODE_ID_WIDTH, arb_id & TO_MASK)


def property_reply_id(node: int) -> int:
    """Id of a property reply of ``node`` (to group 6), e.g. 0x426 for puck 1, 0x546 for the safety puck."""
    return make_id(True, node, GROUP_PROPERTY)


def position_reply_id(node: int) -> int:
    """Id of a position reply of ``node`` (to group 3), e.g. 0x423 for puck 1."""
    return make_id(True, node, GROUP_POSITION)


# Frames of the protocol page
ID_HOST_TO_SAFETY = make_id(False, HOST, SAFETY)
"""0x00A: host -> safety puck, directed GET/SET."""
ID_GET_P_GROUP4 = make_id(True, HOST, GROUP_WAM)
"""0x404: host -> group 4 (per-cycle GET P, SET MODE = 0)."""
ID_TORQUES = make_id(True, HOST, GROUP_TORQUE_LOWER)
"""0x401: host -> group 1, packed torques for pucks 1-4."""
ID_SAFETY_BROADCAST = make_id(True, SAFETY, GROUP_ALL_ACTUATORS)
"""0x540: safety board broadcast (libbarrett discards it; the emulator does not send it)."""
POSITION_REPLY_IDS: tuple[int, int, int, int] = (
    position_reply_id(1),
    position_reply_id(2),
    position_reply_id(3),
    position_reply_id(4),
)
"""0x423, 0x443, 0x463, 0x483."""
PROPERTY_REPLY_IDS: tuple[int, int, int, int] = (
    property_reply_id(1),
    property_reply_id(2),
    property_reply_id(3),
    property_reply_id(4),
)
"""0x426, 0x446, 0x466, 0x486."""
ID_SAFETY_REPLY = property_reply_id(SAFETY)
"""0x546."""
