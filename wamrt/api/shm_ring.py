"""Telemetry snapshots through shared memory: the daemon's loop writes fixed-size binary records, the
state publisher *process* (``wamrt.api.publisher_proc``) reads them, formats JSON and publishes. The JSON
work then never holds the daemon's GIL.

Layout (``multiprocessing.shared_memory``, little endian):

- header (``HEADER``): magic, slot count, record size, ``last_seq`` (the newest complete record; written
  after the record), ``first_seq``, ``stop`` (set by the daemon side), the loop's period-error ``p99``
  (written by the daemon API's side thread a few times a second; NaN: none yet), ``published`` and
  ``dropped`` (written by the reader);
- ``TEXT_SLOTS`` text slots: ``[version, len, json]``; the JSON ``[controller, mode, fault, observer
  layout]`` of a record; rewritten (in the next slot) only when one of them changes;
- ``slots`` record slots, record ``seq`` in slot ``seq % slots``.

A record is ``[seq_begin, body..., seq_end]``. The single writer writes ``seq_begin``, then the body and
``seq_end`` (one ``pack_into``, front to back), then the header's ``last_seq``. The reader reads
``seq_end``, then the body, then ``seq_begin``: both equal to the seq it expects, the body is that record's
(otherwise it was overwritten meanwhile: counted as dropped, like a text slot that no longer holds the
record's text version).
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import time
from collections.abc import Mapping
from multiprocessing import shared_memory
from typing import Any

MAGIC = 0x57414D5254534D31  # "WAMRTSM1"
HEADER = struct.Struct("<QqqqqqdqqQ")  # magic, slots, rec size, last_seq, first_seq, stop, p99, pub, drop, -
HEADER_SIZE = 128
TEXT_SLOTS = 16
TEXT_SIZE = 4096
TEXT_HEAD = struct.Struct("<qq")
MAX_GAINS = 32
N_VEC = 22
"""The state's vector numbers (``payloads.STATE_VECTORS``, two each)."""
# seq_begin | t, 22 vector numbers, 24 impedance numbers, tank, period error, compute, t_cycle, t_irregular
# | overruns, held cycles, late cycles, held joints (bit 0: q1, bit 1: q2), text version, gain count
# | gains | seq_end
RECORD = struct.Struct(f"<q d{N_VEC}d24dddddd qqqqqq {MAX_GAINS}d q")
BODY = struct.Struct(f"<d{N_VEC}d24dddddd qqqqqq {MAX_GAINS}d q")
SEQ = struct.Struct("<q")
_OFF_LAST, _OFF_FIRST, _OFF_STOP, _OFF_P99, _OFF_PUB, _OFF_DROP = 24, 32, 40, 48, 56, 64


def _layout(gains: Mapping[str, Any]) -> list[list[Any]]:
    return [[str(k), len(v)] for k, v in gains.items()]


class RingWriter:
    """The loop side; stands in for the daemon's ``telemetry`` queue (``put``, ``dropped``, ``get_all``)."""

    def __init__(self, slots: int = 4096, gains: Mapping[str, Any] | None = None) -> None:
        self.slots = slots
        self._text_off = HEADER_SIZE
        self._rec_off = HEADER_SIZE + TEXT_SLOTS * TEXT_SIZE
        self.shm = shared_memory.SharedMemory(create=True, size=self._rec_off + slots * RECORD.size)
        self.name = self.shm.name
        buf: Any = self.shm.buf
        self._buf: Any = buf  # None once closed
        HEADER.pack_into(buf, 0, MAGIC, slots, RECORD.size, 0, 0, 0, math.nan, 0, 0, 0)
        self._text_version = 0
        self._text_key: tuple[Any, ...] | None = None
        self._gains: tuple[float, ...] = ()
        self._layout: list[list[Any]] = []
        if gains:
            self._set_gains(gains)
        self._first = True
        self.published_at_close = 0

    # -- the daemon's queue interface ---------------------------------------------------------------------

    @property
    def dropped(self) -> int:
        """Records the reader lost (overwritten before it read them)."""
        return int(SEQ.unpack_from(self._buf, _OFF_DROP)[0])

    @property
    def published(self) -> int:
        return int(SEQ.unpack_from(self._buf, _OFF_PUB)[0])

    def get_all(self, timeout: float) -> list[Any]:
        """Other readers of ``daemon.telemetry`` get nothing (the publisher process reads the ring)."""
        if timeout > 0:
            time.sleep(timeout)
        return []

    def put(self, snap: Any) -> None:
        """Write one ``Snapshot`` (the loop thread; a few us, never blocks)."""
        if snap.gains:
            self._set_gains(snap.gains)
        key = (snap.controller, snap.mode, snap.fault, snap.phase, len(self._layout))
        if key != self._text_key:
            self._write_text(key)
        seq = snap.seq
        off = self._rec_off + (seq % self.slots) * RECORD.size
        buf = self._buf
        g = self._gains
        e, tg = snap.imp_effective, snap.imp_target
        SEQ.pack_into(buf, off, seq)
        held = snap.held
        BODY.pack_into(
            buf, off + 8, snap.t,
            *snap.q, *snap.qd_hat, *snap.tau, *snap.x, *snap.x_d, *snap.xd_hat, *snap.f_hat, *snap.i_e,
            *snap.s, *snap.xd_d, *snap.xdd_d,
            *e.M_d, *e.B_d, *e.K_d, *tg.M_d, *tg.B_d, *tg.K_d,
            snap.tank_j, snap.period_error_us, snap.compute_us, snap.t_cycle, snap.t_irregular,
            snap.overruns, snap.held_cycles, snap.late_cycles, (1 if held[0] else 0) | (2 if held[1] else 0),
            self._text_version, len(g), *g, *_ZEROS[len(g):], seq,
        )  # fmt: skip
        if self._first:
            self._first = False
            SEQ.pack_into(buf, _OFF_FIRST, seq)
        SEQ.pack_into(buf, _OFF_LAST, seq)

    # -- side values ---------------------------------------------------------------------------------------

    def set_p99(self, p99: float | None) -> None:
        struct.pack_into("<d", self._buf, _OFF_P99, math.nan if p99 is None else float(p99))

    def stop(self) -> None:
        SEQ.pack_into(self._buf, _OFF_STOP, 1)

    @property
    def is_open(self) -> bool:
        return self._buf is not None

    def close(self) -> None:
        self.stop()
        self.published_at_close = self.published
        self._buf = None
        with contextlib.suppress(BufferError):  # a late view; the segment goes with the process
            self.shm.close()
        with contextlib.suppress(FileNotFoundError):
            self.shm.unlink()

    def _set_gains(self, gains: Mapping[str, Any]) -> None:
        layout = _layout(gains)
        vals = tuple(float(a) for v in gains.values() for a in v)[:MAX_GAINS]
        if layout != self._layout:
            self._layout = layout
            self._text_key = None
        self._gains = vals

    def _write_text(self, key: tuple[Any, ...]) -> None:
        self._text_key = key
        self._text_version += 1
        v = self._text_version
        raw = json.dumps([key[0], key[1], key[2], key[3], self._layout]).encode()
        if len(raw) > TEXT_SIZE - TEXT_HEAD.size:  # a very long fault reason: shorten it
            fault = key[2][: max(0, len(key[2]) - (len(raw) - TEXT_SIZE) - 64)]
            raw = json.dumps([key[0], key[1], fault, key[3], self._layout]).encode()
            raw = raw[: TEXT_SIZE - TEXT_HEAD.size]
        off = self._text_off + (v % TEXT_SLOTS) * TEXT_SIZE
        SEQ.pack_into(self._buf, off, -1)
        self._buf[off + TEXT_HEAD.size : off + TEXT_HEAD.size + len(raw)] = raw
        SEQ.pack_into(self._buf, off + 8, len(raw))
        SEQ.pack_into(self._buf, off, v)


_ZEROS = (0.0,) * MAX_GAINS
Text = tuple[str, str, str, str, list[list[Any]]]
"""A record's text: controller, mode, fault, phase and the observer gains' layout."""


_NUM_END = 1 + N_VEC + 24
_INT0 = _NUM_END + 5


class Record:
    """One decoded record (what the publisher formats)."""

    __slots__ = (
        "controller", "fault", "gains", "held", "held_cycles", "late_cycles", "mode", "numbers", "phase",
        "seq", "t", "t_cycle", "t_irregular", "tail",
    )  # fmt: skip

    def __init__(self, seq: int, body: tuple[Any, ...], text: Text) -> None:
        self.seq = seq
        self.t = body[0]
        self.numbers = body[1:_NUM_END]
        # tank, period error, compute, overruns
        self.tail = (*body[_NUM_END : _NUM_END + 3], body[_INT0])
        self.t_cycle = body[_NUM_END + 3]
        self.t_irregular = body[_NUM_END + 4]
        self.held_cycles = body[_INT0 + 1]
        self.late_cycles = body[_INT0 + 2]
        bits = body[_INT0 + 3]
        self.held = (bool(bits & 1), bool(bits & 2))
        self.controller, self.mode, self.fault, self.phase, layout = text
        n = body[_INT0 + 5]
        vals = body[_INT0 + 6 : _INT0 + 6 + n]
        gains: dict[str, list[float]] = {}
        i = 0
        for name, k in layout:
            gains[name] = list(vals[i : i + k])
            i += k
        self.gains = gains


class RingReader:
    """The publisher process side."""

    def __init__(self, name: str, untrack: bool = True) -> None:
        """``untrack``: another process owns the segment (False: the writer lives in this process)."""
        self.shm = shared_memory.SharedMemory(name=name)
        if untrack:  # Python < 3.13 registers an attached segment too, and unlinks it when this process ends
            with contextlib.suppress(Exception):
                from multiprocessing import resource_tracker

                # the tracker registered the segment under its POSIX name, with the leading slash
                resource_tracker.unregister("/" + self.shm.name, "shared_memory")
        buf: Any = self.shm.buf
        magic, slots, size = HEADER.unpack_from(buf, 0)[:3]
        if magic != MAGIC or size != RECORD.size:
            raise ValueError(f"{name}: not a wamrt telemetry ring (or another version)")
        self.slots = int(slots)
        self._buf = buf
        self._text_off = HEADER_SIZE
        self._rec_off = HEADER_SIZE + TEXT_SLOTS * TEXT_SIZE
        self.next: int | None = None
        self.dropped = 0
        self._texts: dict[int, Text] = {}

    @property
    def last_seq(self) -> int:
        return int(SEQ.unpack_from(self._buf, _OFF_LAST)[0])

    @property
    def stopped(self) -> bool:
        return bool(SEQ.unpack_from(self._buf, _OFF_STOP)[0])

    @property
    def p99(self) -> float | None:
        v = struct.unpack_from("<d", self._buf, _OFF_P99)[0]
        return None if math.isnan(v) else float(v)

    def report(self, published: int) -> None:
        SEQ.pack_into(self._buf, _OFF_PUB, published)
        SEQ.pack_into(self._buf, _OFF_DROP, self.dropped)

    def read_new(self) -> list[Record]:
        """Every complete record since the last call (records lost to overwriting are counted)."""
        last = self.last_seq
        if last <= 0:
            return []
        if self.next is None:
            first = int(SEQ.unpack_from(self._buf, _OFF_FIRST)[0])
            self.next = max(first, last - self.slots + 1)
            self.dropped += self.next - first  # written before this reader came, already overwritten
        nxt = self.next
        if last < nxt:
            return []
        if last - nxt >= self.slots - 1:  # the writer lapped us: skip to what is surely intact
            skip = last - (self.slots // 2) - nxt
            if skip > 0:
                self.dropped += skip
                nxt += skip
        out: list[Record] = []
        buf = self._buf
        for seq in range(nxt, last + 1):
            off = self._rec_off + (seq % self.slots) * RECORD.size
            end = SEQ.unpack_from(buf, off + RECORD.size - 8)[0]
            body = BODY.unpack_from(buf, off + 8)
            begin = SEQ.unpack_from(buf, off)[0]
            if begin != seq or end != seq:
                self.dropped += 1
                continue
            text = self._text(body[_INT0 + 4])
            if text is None:
                self.dropped += 1
                continue
            out.append(Record(seq, body, text))
        self.next = last + 1
        return out

    def _text(self, version: int) -> Text | None:
        t = self._texts.get(version)
        if t is not None:
            return t
        off = self._text_off + (version % TEXT_SLOTS) * TEXT_SIZE
        v, n = TEXT_HEAD.unpack_from(self._buf, off)
        if v != version:
            return None
        raw = bytes(self._buf[off + TEXT_HEAD.size : off + TEXT_HEAD.size + n])
        if SEQ.unpack_from(self._buf, off)[0] != version:
            return None
        c, m, f, ph, layout = json.loads(raw)
        t = (c, m, f, ph, layout)
        if len(self._texts) > 64:
            self._texts.clear()
        self._texts[version] = t
        return t

    def close(self) -> None:
        self._buf = None
        with contextlib.suppress(BufferError):
            self.shm.close()
