"""Golden vectors and property-based round trips of the puck codec."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from wamrt.protocol import codec, ids, units
from wamrt.protocol.errors import (
    BadHeaderError,
    BadIdError,
    ProtocolError,
    ValueRangeError,
    WrongDlcError,
)
from wamrt.protocol.properties import BOOT_PROPS, MOTOR_TABLE, SAFETY_TABLE, MotorProp, SafetyProp

# --- golden vectors (docs/real-wam.md, the protocol in brief) ---------------------------------------------


def test_golden_packed_torques() -> None:
    assert codec.encode_torques(0, 477, -478, -750) == bytes.fromhex("AA00001DDF88BD12")
    assert codec.decode_torques(bytes.fromhex("AA00001DDF88BD12")) == (0, 477, -478, -750)


def test_golden_joint_torque_chain() -> None:
    pucks = units.joint_torque_to_puck((0.0, 10.0, 0.0, 5.0))
    assert pucks == (0, 477, -478, -750)
    assert codec.encode_torques(*pucks) == bytes.fromhex("AA00001DDF88BD12")


def test_golden_position_minus_two() -> None:
    assert codec.encode_position(-2) == bytes.fromhex("BFFFFE")
    assert codec.decode_position(bytes.fromhex("BFFFFE")) == -2
    # MAN p.48 draws bits 7-6 of byte 0 as 0: the host must ignore them.
    assert codec.decode_position(bytes.fromhex("3FFFFE")) == -2
    assert codec.decode_position(bytes.fromhex("7FFFFE")) == -2


def test_six_byte_position_reply_is_read_from_its_first_three_bytes() -> None:
    # A puck with a joint encoder appends the joint encoder's position (libbarrett motor_puck-inl.h:
    # MotorPositionParser takes 3 or 6 bytes and reads bytes 0-2).
    assert codec.decode_position(bytes.fromhex("BFFFFE80002A")) == -2
    assert codec.decode_position(bytes.fromhex("80002ABFFFFE")) == 42


def test_golden_tl1_reply_and_set() -> None:
    # Barrett's wiki shows safety TL1 = 4731 as DLC 4, AF 00 7B 12: the form of a reply for a 16-bit
    # property. A host SETs it with DLC 6, as libbarrett's Puck::setProperty always does.
    assert codec.encode_reply(int(SafetyProp.TL1), 4731, wide=False) == bytes.fromhex("AF007B12")
    assert codec.decode_set(bytes.fromhex("AF007B12")) == (47, 4731)
    assert codec.encode_set(int(SafetyProp.TL1), 4731) == bytes.fromhex("AF007B120000")


@given(st.integers(0, 127), st.integers(codec.INT16_MIN, codec.INT16_MAX))
def test_every_set_is_dlc_6(prop: int, value: int) -> None:
    data = codec.encode_set(prop, value)
    assert len(data) == 6 and codec.decode_set(data) == (prop, value)


def test_golden_get_p_and_ids() -> None:
    assert codec.GET_P_PAYLOAD == b"\x30"
    assert ids.ID_GET_P_GROUP4 == 0x404
    assert ids.ID_TORQUES == 0x401
    assert ids.ID_HOST_TO_SAFETY == 0x00A
    assert ids.POSITION_REPLY_IDS == (0x423, 0x443, 0x463, 0x483)
    assert ids.PROPERTY_REPLY_IDS == (0x426, 0x446, 0x466, 0x486)
    assert ids.ID_SAFETY_REPLY == 0x546
    assert codec.TORQUE_HEADER == 0xAA


def test_golden_home_counts() -> None:
    assert units.joint_to_counts((0.0, -2.0, 0.0, 3.13)) == (0, -36833, 36832, -36728)


def test_property_ids_and_widths() -> None:
    assert (MotorProp.T, MotorProp.MT, MotorProp.P, MotorProp.CTS, MotorProp.IPNM) == (42, 43, 48, 68, 86)
    assert (SafetyProp.ZERO, SafetyProp.PEN, SafetyProp.VL2, SafetyProp.TL2, SafetyProp.IFAULT) == (
        42,
        43,
        46,
        48,
        55,
    )
    assert MOTOR_TABLE.width(48) == 32 and MOTOR_TABLE.width(68) == 32 and MOTOR_TABLE.width(86) == 16
    assert not MOTOR_TABLE.known(49)  # upper half of P
    assert not MOTOR_TABLE.known(69)  # upper half of CTS
    assert SAFETY_TABLE.width(43) == 32 and SAFETY_TABLE.width(8) == 16
    # libbarrett's PL_Monitor: VERS 0 .. ADDR 6, VALUE 7, LOCK 8, SAVE 9, LOAD 10 (id 8 is not MODE there)
    assert frozenset(range(11)) == BOOT_PROPS
    assert (SafetyProp.SAVE, SafetyProp.LOAD, SafetyProp.DEF) == (30, 31, 32)


# --- ids --------------------------------------------------------------------------------------------------


@given(st.booleans(), st.integers(0, 31), st.integers(0, 31))
def test_id_roundtrip(g: bool, frm: int, to: int) -> None:
    arb = ids.make_id(g, frm, to)
    assert 0 <= arb <= 0x7FF
    assert ids.parse_id(arb) == (g, frm, to)


def test_bad_ids() -> None:
    with pytest.raises(BadIdError):
        ids.parse_id(0x800)
    with pytest.raises(BadIdError):
        ids.make_id(False, 32, 0)


# --- property frames --------------------------------------------------------------------------------------


@given(st.integers(0, 127), st.integers(codec.INT32_MIN, codec.INT32_MAX))
def test_set32_roundtrip(prop: int, value: int) -> None:
    data = codec.encode_set(prop, value)
    assert len(data) == 6
    assert codec.decode_set(data) == (prop, value)
    assert codec.decode_property(data) == (True, prop, value)


@given(st.integers(0, 127), st.integers(codec.INT16_MIN, codec.INT16_MAX))
def test_set16_roundtrip(prop: int, value: int) -> None:
    data = codec.encode_reply(prop, value, wide=False)
    assert len(data) == 4
    assert codec.decode_reply(data) == (prop, value)


@given(st.integers(0, 127))
def test_get_roundtrip(prop: int) -> None:
    assert codec.decode_property(codec.encode_get(prop)) == (False, prop, None)


@pytest.mark.parametrize(
    ("data", "exc"),
    [
        (b"", WrongDlcError),
        (b"\x30\x00", WrongDlcError),
        (b"\xb0\x00\x01", WrongDlcError),
        (b"\xb0\x00\x01\x00\x00", WrongDlcError),
        (b"\x30\x00\x01\x00", BadHeaderError),  # no set bit
        (b"\xb0\x01\x01\x00", BadHeaderError),  # byte 1 != 0
        (b"\x85", BadHeaderError),  # GET with set bit
    ],
)
def test_malformed_property_frames(data: bytes, exc: type[ProtocolError]) -> None:
    with pytest.raises(exc) as info:
        codec.decode_property(data)
    assert info.value.kind == exc.kind


def test_set_value_range() -> None:
    with pytest.raises(ValueRangeError):
        codec.encode_reply(5, 1 << 15, wide=False)
    with pytest.raises(ValueRangeError):
        codec.encode_set(5, 1 << 31)
    with pytest.raises(ValueRangeError):
        codec.encode_reply(5, 1 << 31, wide=True)
    with pytest.raises(ValueRangeError):
        codec.encode_get(128)


# --- positions --------------------------------------------------------------------------------------------


@given(st.integers(codec.POSITION_MIN, codec.POSITION_MAX), st.integers(0, 3))
def test_position_roundtrip(counts: int, top: int) -> None:
    data = codec.encode_position(counts)
    assert len(data) == 3 and data[0] & 0xC0 == 0x80
    assert codec.decode_position(data) == counts
    # whatever bits 7-6 hold, the value is the same
    assert codec.decode_position(bytes((data[0] & 0x3F | top << 6,)) + data[1:]) == counts


@given(st.integers(codec.INT32_MIN, codec.INT32_MAX))
def test_wrap_position_is_low_22_bits(counts: int) -> None:
    w = codec.wrap_position(counts)
    assert codec.POSITION_MIN <= w <= codec.POSITION_MAX
    assert (w - counts) % (1 << 22) == 0


def test_position_errors() -> None:
    with pytest.raises(ValueRangeError):
        codec.encode_position(codec.POSITION_MAX + 1)
    for n in (0, 2, 4, 5, 7, 8):
        with pytest.raises(WrongDlcError):
            codec.decode_position(bytes(n))


# --- torques ----------------------------------------------------------------------------------------------

slot = st.integers(-codec.TORQUE_LIMIT, codec.TORQUE_LIMIT)


@given(slot, slot, slot, slot)
def test_torque_roundtrip(a: int, b: int, c: int, d: int) -> None:
    data = codec.encode_torques(a, b, c, d)
    assert len(data) == 8 and data[0] == 0xAA
    assert codec.decode_torques(data) == (a, b, c, d)


@given(st.floats(-1e6, 1e6, allow_nan=False))
def test_torque_saturate_and_floor(x: float) -> None:
    expected = max(-8191, min(8191, math.floor(x)))
    assert codec.decode_torques(codec.encode_torques(x, 0, -x, 0)) == (
        expected,
        0,
        max(-8191, min(8191, math.floor(-x))),
        0,
    )


def test_torque_errors() -> None:
    with pytest.raises(WrongDlcError):
        codec.decode_torques(bytes.fromhex("AA00001DDF88BD"))
    with pytest.raises(BadHeaderError):
        codec.decode_torques(bytes.fromhex("AB00001DDF88BD12"))
    with pytest.raises(ValueRangeError):
        codec.encode_torques(float("nan"), 0, 0, 0)


# --- PEN --------------------------------------------------------------------------------------------------

field = st.sampled_from(list(codec.FieldState))


@given(field, field, field, field, field, st.integers(0, 0xFFFF))
def test_pen_roundtrip(
    v: codec.FieldState,
    t: codec.FieldState,
    u: codec.FieldState,
    h: codec.FieldState,
    o: codec.FieldState,
    upper: int,
) -> None:
    state = codec.PenState(v, t, u, h, o)
    pen = codec.encode_pen(state, upper)
    assert codec.decode_pen(pen) == state
    assert pen >> 16 == upper


def test_pen_layout() -> None:
    pen = codec.encode_pen(codec.PEN_ALL_SAFE._replace(heartbeat=codec.FieldState.FAULT))
    assert pen == 0b001_100_001_001_001
    with pytest.raises(ValueRangeError):
        codec.decode_pen(0)
