"""A trace of every frame a :class:`~wamrt.protocol.bus.FramePort` sends and receives, written with
python-can's own loggers (``wamrt daemon --bus-log FILE``, ``wamrt emulator --bus-log FILE``).

A ``.log`` file is candump's log format (``can.CanutilsLogWriter``: ``(time) channel ID#DATA R|T`` per
line, ``T`` for a frame this process sent, ``R`` for one it received), which ``canplayer``, ``log2asc``
and python-can's ``can.LogReader`` read; any other suffix python-can knows (``.asc``, ``.blf``, ``.csv``,
``.trc``...) picks that format. Times are the host's wall clock, s (received frames: the
frame's own timestamp, the kernel's on SocketCAN).

The port's thread (the control loop) only appends a tuple to a bounded deque; a writer thread of this
object formats and writes every ``flush_s``. When the writer falls behind by :data:`QUEUE_FRAMES` frames
the oldest are dropped and counted (:attr:`BusLog.dropped`, logged at close), never blocking the loop.

    python -m wamrt.protocol.bus_log FILE.log [--all] [--no-times]

prints the frames the host (node 0) sent, one per line with the time since the first and the gap to the
one before (``--no-times``: id, DLC and data only): two traces (this daemon's, and libbarrett's recorded
with ``candump -L can0``) can then be compared with ``diff``.
"""

from __future__ import annotations

import argparse
import collections
import logging
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import can

log = logging.getLogger(__name__)

QUEUE_FRAMES = 1 << 16
"""Frames the hand-off holds (about 10 s of a 1 kHz loop's 6 frames per cycle)."""
CHUNK_FRAMES = 8
"""The writer yields the GIL after this many frames, so that the loop thread, waking for a reply, waits at
most one chunk (~30 us) behind a burst of writing, not a whole switch interval. Measured here: python-can
writes a frame in ~3.4 us of the writer's CPU, ~5.5 us with these yields; the loop thread's own cost is
:meth:`BusLog.sent` / :meth:`BusLog.received`, ~0.4 us per frame."""


def channel_name(interface: str, channel: str | None) -> str:
    """The interface name a bus log writes on its lines for a (resolved) interface: the SocketCAN
    interface (``vcan0``, ``can0``), or the python-can interface's name (``udp_multicast``, ``virtual``)."""
    if interface == "socketcan":
        return channel or "vcan0"
    return interface


class BusLog:
    """Frames handed off by a port's thread, written to ``path`` by a thread of its own."""

    def __init__(
        self,
        path: str | Path,
        channel: str = "can0",
        *,
        maxlen: int = QUEUE_FRAMES,
        flush_s: float = 0.02,
        clock: Callable[[], float] | None = None,
    ) -> None:
        """``channel``: the interface name written on every line; ``clock``: stamps every frame, sent and
        received, instead of the wall clock and the frames' own timestamps (emulator time in lock-step
        runs)."""
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ValueError(f"bus log {self.path}: no such directory {self.path.parent}")
        try:
            self._writer = can.Logger(str(self.path))
        except ValueError as e:  # python-can: unknown suffix
            raise ValueError(f"bus log {self.path}: {e}") from None
        except OSError as e:
            raise ValueError(f"bus log {self.path}: {e.strerror or e}") from None
        self.channel = channel
        self._clock = clock
        self._dq: collections.deque[tuple[float, int, bytes, bool]] = collections.deque(maxlen=maxlen)
        self.handed = 0
        """Frames handed off (the port's thread is the only writer)."""
        self.written = 0
        """Frames written (the writer thread is the only writer)."""
        self._flush_s = flush_s
        self._write_lock = threading.Lock()
        """Held while writing (the writer thread, :meth:`flush`, :meth:`close`), never by the port's."""
        self._stop = threading.Event()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="bus-log", daemon=True)
        self._thread.start()

    # --- the port's side: cheap, never blocks ------------------------------------------------------------

    def sent(self, arb_id: int, data: bytes) -> None:
        """A frame the port sent."""
        clock = self._clock
        self.handed += 1
        self._dq.append((time.time() if clock is None else clock(), arb_id, data, False))

    def received(self, arb_id: int, data: bytes, timestamp: float) -> None:
        """A frame the port received (``timestamp``: its own, s)."""
        clock = self._clock
        self.handed += 1
        self._dq.append((timestamp if clock is None else clock(), arb_id, data, True))

    # --- the writer's side ---------------------------------------------------------------------------

    @property
    def dropped(self) -> int:
        """Frames dropped because the writer fell behind (exact once closed)."""
        return max(0, self.handed - self.written - len(self._dq))

    def _write_pending(self) -> None:
        with self._write_lock:
            self._write_locked()

    def _write_locked(self) -> None:
        dq = self._dq
        on_message = self._writer.on_message_received
        channel = self.channel
        n = 0
        while True:
            try:
                t, arb_id, data, rx = dq.popleft()
            except IndexError:
                break
            n += 1
            if n % CHUNK_FRAMES == 0:
                time.sleep(0)  # releases the GIL: a waiting loop thread takes it now
            on_message(
                can.Message(
                    timestamp=t,
                    arbitration_id=arb_id,
                    data=data,
                    is_extended_id=False,
                    is_rx=rx,
                    channel=channel,
                )
            )
            self.written += 1
        f = getattr(self._writer, "file", None)
        if f is not None:
            f.flush()

    def _run(self) -> None:
        while not self._stop.wait(self._flush_s):
            self._write_pending()

    def flush(self) -> None:
        """Write what is queued now (from any thread but the port's; the writer does it every ``flush_s``)."""
        if not self._closed:
            self._write_pending()

    def close(self) -> None:
        """Write everything still queued and close the file; logs the frames dropped, if any."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        self._write_pending()
        self._writer.stop()
        if self.dropped:
            log.warning("bus log %s: %d frames dropped (the writer fell behind)", self.path, self.dropped)


# --- reading a trace ---------------------------------------------------------------------------------------


def read_frames(path: str | Path) -> Iterator[can.Message]:
    """The frames of a log file python-can reads (``.log``, ``.asc``, ``.blf``...), in file order."""
    with can.LogReader(str(path)) as reader:
        yield from reader


def host_lines(messages: Iterator[can.Message], all_frames: bool = False, times: bool = True) -> list[str]:
    """One line per frame the host (node 0) sent (``all_frames``: every frame): time since the first
    (ms), gap to the one before (ms) (unless not ``times``), id, DLC, data."""
    out = []
    t0: float | None = None
    last = 0.0
    for m in messages:
        if m.is_error_frame or m.is_remote_frame or m.is_extended_id:
            continue
        if not all_frames and (m.arbitration_id >> 5) & 0x1F != 0:
            continue
        t = float(m.timestamp)
        if t0 is None:
            t0 = last = t
        data = bytes(m.data)
        frame = f"{m.arbitration_id:03X} [{len(data)}] {data.hex(' ').upper()}"
        out.append(f"{(t - t0) * 1e3:10.3f} {(t - last) * 1e3:9.3f}  {frame}" if times else frame)
        last = t
    return out


def main(argv: list[str] | None = None) -> int:
    """Print a trace's host frames (see the module docstring)."""
    ap = argparse.ArgumentParser(
        prog="python -m wamrt.protocol.bus_log",
        description="The frames the host (node 0) sent in a candump/python-can log, one per line: time since "
        "the first and gap to the previous (ms), id, DLC, data. Diff two of them to compare start-ups.",
    )
    ap.add_argument("file", help="a log python-can reads: .log (candump -L), .asc, .blf, .csv, .trc")
    ap.add_argument("--all", action="store_true", help="every frame, not only the host's")
    ap.add_argument("--no-times", action="store_true", help="id, DLC and data only (for a diff)")
    args = ap.parse_args(argv)
    try:
        lines = host_lines(read_frames(args.file), args.all, not args.no_times)
    except (OSError, ValueError) as e:
        print(f"bus_log: {args.file}: {e}", file=sys.stderr)
        return 2
    for line in lines:
        print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
