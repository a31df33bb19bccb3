"""python-can's ``udp_multicast`` wire format for classic standard-id data frames, packed and parsed without a
dict per frame.

Each datagram is one msgpack map, as ``can.interfaces.udp_multicast.utils.pack_message`` writes it: the keys
timestamp, arbitration_id, is_extended_id, is_remote_frame, is_error_frame, channel, dlc, data, is_fd,
bitrate_switch and error_state_indicator, in that order. A classic data frame with no channel always has the
same bytes around three variable fields (the float64 timestamp, the id's integer, dlc and data), so
:func:`pack_frame` joins constant runs and :func:`unpack_frame` recognises them with ``startswith`` at fixed
offsets. Any other datagram (another key order, a channel name, an FD or error frame) takes msgpack's
general decoder, so what is accepted is exactly what msgpack and the frame's flags accept.
"""

from __future__ import annotations

from typing import Any

import msgpack

_HEAD = b"\x8b\xa9timestamp\xcb"
"""Map of 11 entries; key "timestamp"; float64 marker (8 bytes follow)."""
_ID_KEY = b"\xaearbitration_id"
_ID_AT = len(_HEAD) + 8
_ID_VALUE_AT = _ID_AT + len(_ID_KEY)
_FLAGS = b"\xaeis_extended_id\xc2\xafis_remote_frame\xc2\xaeis_error_frame\xc2\xa7channel\xc0\xa3dlc"
"""The three flags false, channel nil, then the key "dlc"."""
_DATA_KEY = b"\xa4data\xc4"
"""Key "data", bin 8 marker (length byte follows)."""
_TAIL = b"\xa5is_fd\xc2\xaebitrate_switch\xc2\xb5error_state_indicator\xc2"
_ZERO_TIME = bytes(8)

MAX_STANDARD_ID = 0x7FF


def pack_frame(arb_id: int, data: bytes) -> bytes:
    """The datagram python-can sends for a classic standard-id data frame (timestamp 0.0, no channel).

    ``arb_id`` 0..0x7FF, ``data`` at most 8 bytes (ValueError otherwise)."""
    n = len(data)
    if not 0 <= arb_id <= MAX_STANDARD_ID or n > 8:
        raise ValueError(f"not a classic standard-id frame: id {arb_id:#x}, {n} data bytes")
    if arb_id < 0x80:
        id_bytes = bytes((arb_id,))
    elif arb_id < 0x100:
        id_bytes = bytes((0xCC, arb_id))
    else:
        id_bytes = bytes((0xCD, arb_id >> 8, arb_id & 0xFF))
    return b"".join(
        (_HEAD, _ZERO_TIME, _ID_KEY, id_bytes, _FLAGS, bytes((n,)), _DATA_KEY, bytes((n,)), data, _TAIL)
    )


def unpack_frame(raw: bytes) -> tuple[int, bytes] | None:
    """(arbitration id, payload) of a datagram; None for a remote, error, extended-id or FD frame.

    Raises ValueError (or another exception from msgpack) for a datagram that is not a frame map."""
    if raw.startswith(_HEAD) and raw.startswith(_ID_KEY, _ID_AT):
        try:
            b = raw[_ID_VALUE_AT]
            if b < 0x80:
                arb_id = b
                p = _ID_VALUE_AT + 1
            elif b == 0xCC:
                arb_id = raw[_ID_VALUE_AT + 1]
                p = _ID_VALUE_AT + 2
            elif b == 0xCD:
                arb_id = raw[_ID_VALUE_AT + 1] << 8 | raw[_ID_VALUE_AT + 2]
                p = _ID_VALUE_AT + 3
            else:
                arb_id = -1
                p = 0
            if arb_id >= 0 and raw.startswith(_FLAGS, p):
                p += len(_FLAGS) + 1  # the dlc (a positive fixint; python-can does not check it either)
                if raw[p - 1] < 0x80 and raw.startswith(_DATA_KEY, p):
                    p += len(_DATA_KEY)
                    n = raw[p]
                    p += 1
                    if len(raw) == p + n + len(_TAIL) and raw.endswith(_TAIL):
                        return arb_id, raw[p : p + n]
        except IndexError:
            pass  # shorter than its own layout says: let msgpack report it
    return _unpack_general(raw)


def _unpack_general(raw: bytes) -> tuple[int, bytes] | None:
    d: Any = msgpack.unpackb(raw)
    if not isinstance(d, dict):
        raise ValueError("not a frame map")
    if d["is_error_frame"] or d["is_remote_frame"] or d["is_extended_id"] or d["is_fd"]:
        return None
    arb_id = d["arbitration_id"]
    if not isinstance(arb_id, int):
        raise ValueError(f"arbitration_id is not an integer: {arb_id!r}")
    return arb_id, bytes(d["data"])
