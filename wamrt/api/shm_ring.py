"""Telemetry snapshots through shared memory: the daemon's loop writes fixed-size binary records, the
state publisher *process* (``wamrt.api.publisher_proc``) reads them, formats JSON and publishes. The JSON
work then never holds the daemon's GIL.

Layout (``multiprocessing.shared_memory``, little endian):

- header (``HEADER``): magic, slot count, record size, ``last_seq`` (the newest complete record; written
  after the record), ``first_seq``, ``stop`` (set by the daemon side), the loop's period-error ``p99``
  (written by the daemon API's side thread a few times a second; NaN: none yet), ``published`` and
  ``dropped`` (written by the reader);
- ``TEXT_SLOTS`` text slots: ``[version, len, json]``; the JSON ``[string fields..., observer layout]`` of
  a record (the state's string fields in declaration order: controller, mode, fault, phase); rewritten (in
  the next slot) only when one of them changes;
- ``slots`` record slots, record ``seq`` in slot ``seq % slots``.

A record is ``[seq_begin, body..., seq_end]``; the body's layout is derived from the state's declaration
(``wamrt.wire.state.LAYOUT``: its numbers, then its integers, the text version, the gains). The single writer
writes ``seq_begin``, then the body and ``seq_end`` (one ``pack_into``, front to back), then the header's
``last_seq``. The reader reads ``seq_end``, then the body, then ``seq_begin``: both equal to the seq it
expects, the body is that record's (otherwise it was overwritten meanwhile: counted as dropped, like a text
slot that no longer holds the record's text version).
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

from wamrt.wire.state import LAYOUT, MAX_GAINS

MAGIC = 0x57414D5254534D31  # "WAMRTSM1"
HEADER = struct.Struct("<QqqqqqdqqQ")  # magic, slots, rec size, last_seq, first_seq, stop, p99, pub, drop, -
HEADER_SIZE = 128
TEXT_SLOTS = 16
TEXT_SIZE = 4096
TEXT_HEAD = struct.Struct("<qq")
RECORD = LAYOUT.record_struct
"""seq_begin, then ``BODY``."""
BODY = LAYOUT.body
_PACK = LAYOUT.pack_into
_TEXT_KEY = LAYOUT.text_key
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
        key = _TEXT_KEY(snap, len(self._layout))
        if key != self._text_key:
            self._write_text(key)
        seq = snap.seq
        off = self._rec_off + (seq % self.slots) * RECORD.size
        buf = self._buf
        SEQ.pack_into(buf, off, seq)
        _PACK(buf, off + 8, snap, self._text_version, self._gains)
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
        strings = list(key[:-1])
        raw = json.dumps([*strings, self._layout]).encode()
        if len(raw) > TEXT_SIZE - TEXT_HEAD.size:  # a very long fault reason: shorten it
            i = LAYOUT.text_fields.index("fault")
            strings[i] = strings[i][: max(0, len(strings[i]) - (len(raw) - TEXT_SIZE) - 64)]
            raw = json.dumps([*strings, self._layout]).encode()[: TEXT_SIZE - TEXT_HEAD.size]
        off = self._text_off + (v % TEXT_SLOTS) * TEXT_SIZE
        SEQ.pack_into(self._buf, off, -1)
        self._buf[off + TEXT_HEAD.size : off + TEXT_HEAD.size + len(raw)] = raw
        SEQ.pack_into(self._buf, off + 8, len(raw))
        SEQ.pack_into(self._buf, off, v)


Text = tuple[tuple[str, ...], list[list[Any]]]
"""A record's text: the state's string fields and the observer gains' layout."""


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

    def read_new(self) -> list[Any]:
        """Every complete record since the last call, as ``Snapshot`` s (records lost to overwriting are
        counted)."""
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
        out: list[Any] = []
        buf = self._buf
        for seq in range(nxt, last + 1):
            off = self._rec_off + (seq % self.slots) * RECORD.size
            end = SEQ.unpack_from(buf, off + RECORD.size - 8)[0]
            body = BODY.unpack_from(buf, off + 8)
            begin = SEQ.unpack_from(buf, off)[0]
            if begin != seq or end != seq:
                self.dropped += 1
                continue
            text = self._text(LAYOUT.text_version(body))
            if text is None:
                self.dropped += 1
                continue
            out.append(LAYOUT.unpack(body, text[0], text[1]))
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
        *strings, layout = json.loads(raw)
        t = (tuple(strings), layout)
        if len(self._texts) > 64:
            self._texts.clear()
        self._texts[version] = t
        return t

    def close(self) -> None:
        self._buf = None
        with contextlib.suppress(BufferError):
            self.shm.close()
