"""The udp_multicast wire format without msgpack's dict: byte-for-byte what python-can packs, and decoded
exactly as msgpack's general decoder decodes (including what it rejects)."""

from __future__ import annotations

import random

import can
import pytest
from can.interfaces.udp_multicast.utils import pack_message

from wamrt.protocol.udp_wire import _unpack_general, pack_frame, unpack_frame


def _frames(n: int, seed: int) -> list[tuple[int, bytes]]:
    rnd = random.Random(seed)
    out = [(0, b""), (0x7F, b"\x01"), (0x80, b"\x02"), (0xFF, b"\x03"), (0x100, b"\x04"), (0x7FF, bytes(8))]
    for _ in range(n):
        out.append((rnd.randint(0, 0x7FF), bytes(rnd.randint(0, 255) for _ in range(rnd.randint(0, 8)))))
    return out


def _outcome(fn: object, raw: bytes) -> object:
    try:
        return ("ok", fn(raw))  # type: ignore[operator]
    except Exception:
        return ("error",)


def test_packed_frames_are_the_bytes_python_can_sends() -> None:
    for arb_id, data in _frames(2000, 1):
        msg = can.Message(arbitration_id=arb_id, data=data, is_extended_id=False, timestamp=0.0)
        assert pack_frame(arb_id, data) == pack_message(msg), (arb_id, data)


def test_python_can_datagrams_decode_to_their_id_and_payload() -> None:
    rnd = random.Random(2)
    for arb_id, data in _frames(2000, 3):
        ts = rnd.choice([0.0, rnd.uniform(0.0, 2e9)])
        raw = pack_message(can.Message(arbitration_id=arb_id, data=data, is_extended_id=False, timestamp=ts))
        assert unpack_frame(raw) == (arb_id, data)


def test_frames_that_are_not_classic_data_frames_are_skipped_or_decoded_generally() -> None:
    kinds = [
        can.Message(arbitration_id=0x123, is_remote_frame=True, is_extended_id=False),
        can.Message(arbitration_id=0x123, is_error_frame=True, is_extended_id=False),
        can.Message(arbitration_id=0x1234567, data=b"\x01", is_extended_id=True),
        can.Message(arbitration_id=0x123, data=bytes(12), is_fd=True, is_extended_id=False),
    ]
    for msg in kinds:
        assert unpack_frame(pack_message(msg)) is None
    named = can.Message(arbitration_id=0x321, data=b"\x09\x08", is_extended_id=False, channel="vcan0")
    assert unpack_frame(pack_message(named)) == (0x321, b"\x09\x08")  # another layout: the general path


def test_every_truncation_and_byte_change_decodes_as_msgpack_decodes_it() -> None:
    """The fast path never accepts what the general decoder would reject or read differently."""
    rnd = random.Random(4)
    for arb_id, data in _frames(30, 5):
        raw = pack_frame(arb_id, data)
        for k in range(len(raw)):
            cut = raw[:k]
            assert _outcome(unpack_frame, cut) == _outcome(_unpack_general, cut)
            assert _outcome(unpack_frame, cut)[0] == "error"
            for value in (rnd.randint(0, 255), raw[k] ^ 0x01, 0xC0):
                changed = raw[:k] + bytes((value,)) + raw[k + 1 :]
                assert _outcome(unpack_frame, changed) == _outcome(_unpack_general, changed), (k, value)
        assert _outcome(unpack_frame, raw + b"\x00") == _outcome(_unpack_general, raw + b"\x00")


def test_garbage_is_an_error_not_a_frame() -> None:
    for raw in (b"", b"\x00", b"\xc1", b"\x93\x01\x02\x03", b"hello world"):
        with pytest.raises(Exception):  # noqa: B017 - msgpack raises several exception types
            unpack_frame(raw)


def test_frames_outside_classic_can_are_refused() -> None:
    with pytest.raises(ValueError, match="classic standard-id"):
        pack_frame(0x800, b"")
    with pytest.raises(ValueError, match="classic standard-id"):
        pack_frame(-1, b"")
    with pytest.raises(ValueError, match="classic standard-id"):
        pack_frame(0x10, bytes(9))


def test_a_port_counts_a_frame_it_cannot_send_and_sends_nothing() -> None:
    from wamrt.protocol.bus import FramePort, open_bus

    port = random.randint(45000, 60000)
    a = FramePort(open_bus("udp_multicast", port=port))
    b = FramePort(open_bus("udp_multicast", port=port))
    try:
        assert not a.send(0x800, b"\x01")  # an 11-bit id cannot be 0x800
        assert not a.send(0x100, bytes(9))
        assert a.send_errors == 2 and a.sent == 0
        assert b.recv(0.1) is None
    finally:
        a.close()
        b.close()
