"""Typed errors of the WAM puck protocol.

Every malformed or unexpected frame raises a subclass of :class:`ProtocolError`; each subclass carries a
stable ``kind`` string so that receivers (host driver, emulated pucks) can count errors per kind.
"""

from __future__ import annotations


class ProtocolError(ValueError):
    """Base class: a frame or value that the puck protocol does not allow."""

    kind = "protocol"


class WrongDlcError(ProtocolError):
    """The payload length (DLC) is not the one the frame type requires."""

    kind = "wrong_dlc"


class BadHeaderError(ProtocolError):
    """Byte 0 (property id / set bit) or byte 1 (must be 0) of a payload is wrong."""

    kind = "bad_header"


class UnknownPropertyError(ProtocolError):
    """The property id is not in the table of the addressed puck (or is the upper half of a 32-bit one)."""

    kind = "unknown_property"


class UnknownNodeError(ProtocolError):
    """A frame came from, or was addressed to, a node that is not part of the arm."""

    kind = "unknown_node"


class BadIdError(ProtocolError):
    """The arbitration id is not an 11-bit standard id."""

    kind = "bad_id"


class ValueRangeError(ProtocolError):
    """A value does not fit the width of its field (16-/32-bit property, 22-bit position)."""

    kind = "value_range"


class StartupError(RuntimeError):
    """The arm did not answer as a 4-DOF WAM (missing pucks, wrong firmware, safety not idle...)."""
