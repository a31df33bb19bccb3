"""Pure encode/decode functions of the WAM puck protocol payloads (no python-can, no state).

All functions take or return the 0-8 byte payload of one classic CAN frame; the arbitration id is handled by
:mod:`wamrt.protocol.ids`. Layouts (docs/real-wam.md, "The protocol in brief"):

- GET: DLC 1, ``[id]`` (bit 7 clear).
- SET: ``[0x80 | id, 0x00, value little-endian]``, always DLC 6 (libbarrett's ``Puck::setProperty`` and
  btclient's ``compile`` never send a shorter one, whatever the property's width).
- Property reply: the layout of a SET, DLC 6 (32-bit property) or 4 (16-bit), sign-extended from the top
  bit of the last byte. A decoder takes both lengths (libbarrett's parser does).
- Position reply: DLC 3, 22-bit big-endian two's complement, byte 0 = ``0x80 | (v >> 16 & 0x3F)``;
  bits 7-6 of byte 0 are ignored on decode. Pucks with a joint encoder send DLC 6 (bytes 3-5: the joint
  encoder, same packing); the motor position is the first three bytes either way.
- Packed torques: DLC 8, ``[0xAA]`` + 56-bit big-endian string of four 14-bit two's-complement values,
  slot 1 first, saturated to +-8191 and floored before packing.

Malformed payloads raise a :class:`~wamrt.protocol.errors.ProtocolError` subclass.
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import NamedTuple

from wamrt.protocol.errors import BadHeaderError, ValueRangeError, WrongDlcError
from wamrt.protocol.properties import MotorProp

SET_BIT = 0x80
PROP_MASK = 0x7F

POSITION_BITS = 22
POSITION_MIN = -(1 << (POSITION_BITS - 1))
POSITION_MAX = (1 << (POSITION_BITS - 1)) - 1
POSITION_DLC = 3
POSITION_DLC_JOINT_ENCODER = 6
"""A puck with a joint encoder appends the joint encoder's position (same packing) to its reply."""
SET_DLC = 6

TORQUE_BITS = 14
TORQUE_LIMIT = 8191
"""Packed torques are saturated to +-8191 puck units (never -8192)."""
TORQUE_DLC = 8
TORQUE_HEADER = SET_BIT | int(MotorProp.T)
"""0xAA: byte 0 of a packed-torque frame."""

INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1

GET_P_PAYLOAD = bytes((int(MotorProp.P),))
"""``30``: the per-cycle GET P payload."""


class PropertyFrame(NamedTuple):
    """A decoded GET (``is_set`` False, ``value`` None) or SET / reply (``is_set`` True)."""

    is_set: bool
    prop: int
    value: int | None


def _check_prop(prop: int) -> None:
    if not 0 <= prop <= PROP_MASK:
        raise ValueRangeError(f"property id out of range 0..127: {prop}")


def encode_get(prop: int) -> bytes:
    """GET payload (DLC 1) for property ``prop`` (0..127)."""
    _check_prop(prop)
    return bytes((prop,))


def decode_get(data: bytes) -> int:
    """Property id of a GET payload; raises on DLC != 1 or a set bit."""
    if len(data) != 1:
        raise WrongDlcError(f"GET must have DLC 1, got {len(data)}")
    if data[0] & SET_BIT:
        raise BadHeaderError(f"GET with set bit: {data[0]:#04x}")
    return data[0]


def encode_set(prop: int, value: int) -> bytes:
    """SET payload: always DLC 6, a signed 32-bit value (-2**31..2**31-1), as libbarrett sends it.

    The width of the property does not change the frame; a value too wide for a 16-bit property is the
    receiver's to refuse (the emulated pucks count it, ``value_range``).
    """
    _check_prop(prop)
    if not INT32_MIN <= value <= INT32_MAX:
        raise ValueRangeError(f"32-bit value out of range: {value}")
    v = value & 0xFFFFFFFF
    return bytes((SET_BIT | prop, 0, v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF, (v >> 24) & 0xFF))


def encode_reply(prop: int, value: int, wide: bool) -> bytes:
    """Property reply payload (sent to group 6): the layout of a SET, DLC 6 if ``wide`` (a 32-bit
    property, -2**31..2**31-1) else DLC 4 (a 16-bit one, -2**15..2**15-1)."""
    if wide:
        return encode_set(prop, value)
    _check_prop(prop)
    if not INT16_MIN <= value <= INT16_MAX:
        raise ValueRangeError(f"16-bit value out of range: {value}")
    v = value & 0xFFFF
    return bytes((SET_BIT | prop, 0, v & 0xFF, (v >> 8) & 0xFF))


def decode_set(data: bytes) -> tuple[int, int]:
    """(property id, signed value) of a SET or reply payload (DLC 4 or 6, byte 0 bit 7 set, byte 1 = 0).

    DLC 4 is how pucks reply for 16-bit properties; as a SET it is shorter than any Barrett host sends
    (the emulated pucks take it and count it, ``short_set``)."""
    n = len(data)
    if n not in (4, 6):
        raise WrongDlcError(f"SET/reply must have DLC 4 or 6, got {n}")
    b0 = data[0]
    if not b0 & SET_BIT:
        raise BadHeaderError(f"SET/reply without set bit: {b0:#04x}")
    if data[1] != 0:
        raise BadHeaderError(f"SET/reply byte 1 must be 0, got {data[1]:#04x}")
    if n == 6:
        v = data[2] | data[3] << 8 | data[4] << 16 | data[5] << 24
        if v & 0x80000000:
            v -= 1 << 32
    else:
        v = data[2] | data[3] << 8
        if v & 0x8000:
            v -= 1 << 16
    return b0 & PROP_MASK, v


decode_reply = decode_set
"""Replies have the layout of a SET."""


def decode_property(data: bytes) -> PropertyFrame:
    """Classify and decode a directed/group property frame: GET (DLC 1) or SET (DLC 4/6)."""
    if len(data) == 1:
        return PropertyFrame(False, decode_get(data), None)
    prop, value = decode_set(data)
    return PropertyFrame(True, prop, value)


def wrap_position(counts: int) -> int:
    """The low 22 bits of a (32-bit) puck position, as a signed value: what a position reply carries."""
    v = counts & 0x3FFFFF
    return v - (1 << POSITION_BITS) if v & 0x200000 else v


def encode_position(counts: int) -> bytes:
    """Position reply payload (DLC 3) for ``counts`` in -2**21..2**21-1; e.g. -2 -> ``BF FF FE``."""
    if not POSITION_MIN <= counts <= POSITION_MAX:
        raise ValueRangeError(f"22-bit position out of range: {counts}")
    v = counts & 0x3FFFFF
    return bytes((0x80 | (v >> 16), (v >> 8) & 0xFF, v & 0xFF))


def decode_position(data: bytes) -> int:
    """Signed counts of a position reply: DLC 3, or DLC 6 from a puck with a joint encoder (the motor
    position is the first three bytes, as libbarrett reads it); bits 7-6 of byte 0 are ignored."""
    n = len(data)
    if n != POSITION_DLC and n != POSITION_DLC_JOINT_ENCODER:
        raise WrongDlcError(f"position reply must have DLC 3 or 6, got {n}")
    v = (data[0] & 0x3F) << 16 | data[1] << 8 | data[2]
    return v - (1 << POSITION_BITS) if v & 0x200000 else v


def saturate_torque(value: float) -> int:
    """Floor and saturate one puck torque to +-8191 (the packer's rule)."""
    if value != value:  # NaN
        raise ValueRangeError("NaN torque")
    if value >= TORQUE_LIMIT:
        return TORQUE_LIMIT
    if value <= -TORQUE_LIMIT:
        return -TORQUE_LIMIT
    return math.floor(value)


def encode_torques(t1: float, t2: float, t3: float, t4: float) -> bytes:
    """Packed-torque payload (DLC 8) for slots 1-4 in puck units (floored, saturated to +-8191).

    Golden: (0, 477, -478, -750) -> ``AA 00 00 1D DF 88 BD 12``.
    """
    v = (
        (saturate_torque(t1) & 0x3FFF) << 42
        | (saturate_torque(t2) & 0x3FFF) << 28
        | (saturate_torque(t3) & 0x3FFF) << 14
        | (saturate_torque(t4) & 0x3FFF)
    )
    return bytes((TORQUE_HEADER,)) + v.to_bytes(7, "big")


def _s14(v: int) -> int:
    v &= 0x3FFF
    return v - (1 << TORQUE_BITS) if v & 0x2000 else v


def decode_torques(data: bytes) -> tuple[int, int, int, int]:
    """Slots 1-4 (puck units) of a packed-torque payload; raises on DLC != 8 or header != 0xAA."""
    if len(data) != TORQUE_DLC:
        raise WrongDlcError(f"packed torques must have DLC 8, got {len(data)}")
    if data[0] != TORQUE_HEADER:
        raise BadHeaderError(f"packed torques header must be 0xAA, got {data[0]:#04x}")
    v = int.from_bytes(data[1:8], "big")
    return (_s14(v >> 42), _s14(v >> 28), _s14(v >> 14), _s14(v))


# --- Safety puck PEN (32-bit pendant state) -------------------------------------------------------------


class FieldState(IntEnum):
    """One 3-bit one-hot field of PEN: bit0 safe, bit1 warning, bit2 fault."""

    SAFE = 1
    WARN = 2
    FAULT = 4


class PenState(NamedTuple):
    """The five status fields of PEN (bits 0-2, 3-5, 6-8, 9-11, 12-14)."""

    velocity: FieldState
    torque: FieldState
    voltage: FieldState
    heartbeat: FieldState
    other: FieldState


PEN_ALL_SAFE = PenState(FieldState.SAFE, FieldState.SAFE, FieldState.SAFE, FieldState.SAFE, FieldState.SAFE)


def encode_pen(state: PenState, upper: int = 0) -> int:
    """PEN value from the five fields; ``upper`` holds bits 16-31 (display, lights, buttons) verbatim."""
    v = 0
    for i, f in enumerate(state):
        v |= int(f) << (3 * i)
    return v | (upper & 0xFFFF) << 16


def decode_pen(pen: int) -> PenState:
    """Five fields of a PEN value; raises :class:`ValueRangeError` if a field is not one-hot."""
    fields = []
    for i in range(5):
        f = (pen >> (3 * i)) & 0x7
        if f not in (1, 2, 4):
            raise ValueRangeError(f"PEN field {i} is not one-hot: {f:#o} in {pen:#x}")
        fields.append(FieldState(f))
    return PenState(*fields)
