"""A trace of every frame a :class:`~wamrt.protocol.bus.FramePort` sends and receives, written with
python-can's own loggers (``wamrt daemon --bus-log FILE``, ``wamrt emulator --bus-log FILE``).

A ``.log`` file is candump's log format (``can.CanutilsLogWriter``: ``(time) channel ID#DATA R|T`` per
line, ``T`` for a frame this process sent, ``R`` for one it received), which ``canplayer``, ``log2asc``
and python-can's ``can.LogReader`` read; any other suffix python-can knows (``.asc``, ``.blf``, ``.csv``,
``.trc``...) picks that format. Times are the host's wall clock, s (received frames: the frame's own
timestamp, the kernel's on SocketCAN).

Three stages, so that the control loop does almost nothing and shares its interpreter lock with almost
nothing: the port's thread appends a tuple to a bounded deque (:meth:`BusLog.sent`, ~0.4 us); a thread of
this object packs what is queued every ``flush_s`` into 20-byte records and writes them to a pipe (~0.5 us
per frame under the lock, the write itself releases it); a child process (``python -m
wamrt.protocol.bus_log --write FILE``) formats them with python-can (~3.4 us per frame, on its own
interpreter). When the child falls behind, the pipe fills, the thread waits on it and the deque drops its
oldest frames once :data:`QUEUE_FRAMES` are queued: counted (:attr:`BusLog.dropped`) and logged at close,
never blocking the loop. The child ignores SIGINT and SIGTERM (a Ctrl-C or ``systemctl stop`` reaches the
whole process group) and ends when the pipe closes, after writing everything it was given.

    python -m wamrt.protocol.bus_log FILE.log [--all] [--no-times]

prints the frames the host (node 0) sent, one per line with the time since the first and the gap to the
one before (``--no-times``: id, DLC and data only): two traces (this daemon's, and libbarrett's recorded
with ``candump -L can0``) can then be compared with ``diff``.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import logging
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO

import can

BUS_LOG_HELP = (
    "write every frame sent and received to FILE with python-can's loggers (.log: candump's format, "
    "read by canplayer and log2asc; .asc, .blf, .csv, .trc also work); see docs/real-wam.md"
)
"""The ``--bus-log`` option's help, for the daemon and the emulator."""

log = logging.getLogger(__name__)

QUEUE_FRAMES = 1 << 16
"""Frames the hand-off holds (about 10 s of a 1 kHz loop's 6 frames per cycle)."""
RECORD = struct.Struct("<dHBB8s")
"""One frame on the pipe to the writer process: time (s), id, direction (1: received), DLC, data."""
SYNC = 0xFF
"""A record with this DLC asks the writer process to flush its file and answer ``SYNC <n>``."""
_START_TIMEOUT_S = 30.0


def channel_name(interface: str, channel: str | None) -> str:
    """The interface name a bus log writes on its lines for a (resolved) interface: the SocketCAN
    interface (``vcan0``, ``can0``), or the python-can interface's name (``udp_multicast``, ``virtual``)."""
    if interface == "socketcan":
        return channel or "vcan0"
    return interface


class BusLog:
    """Frames handed off by a port's thread, written to ``path`` by a writer process (module docstring)."""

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
        runs). Raises ValueError, naming the reason, if the file cannot be written."""
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise ValueError(f"bus log {self.path}: no such directory {self.path.parent}")
        cmd = [
            sys.executable,
            "-m",
            "wamrt.protocol.bus_log",
            "--write",
            str(self.path),
            "--channel",
            channel,
        ]
        self._proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=False)
        assert self._proc.stdin is not None and self._proc.stdout is not None
        self._pipe: IO[bytes] = self._proc.stdin
        self._answers: IO[bytes] = self._proc.stdout
        first = self._answer()
        if first != "READY":
            self._proc.stdin.close()
            self._proc.wait(_START_TIMEOUT_S)
            raise ValueError(
                f"bus log {self.path}: {first.removeprefix('ERROR ') or 'the writer did not start'}"
            )
        self.channel = channel
        self._clock = clock
        self._dq: collections.deque[tuple[float, int, bytes, bool]] = collections.deque(maxlen=maxlen)
        self.handed = 0
        """Frames handed off (the port's thread is the only writer)."""
        self.written = 0
        """Frames passed to the writer process (exact, written to the file, once closed)."""
        self.lost = 0
        """Frames lost because the writer process had died."""
        self._flush_s = flush_s
        self._write_lock = threading.Lock()
        """Held while passing frames on (the thread, :meth:`flush`, :meth:`close`), never by the port's."""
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
        """Frames not in the file: dropped because the writer fell behind, or lost with a dead writer
        (exact once closed)."""
        return max(0, self.handed - self.written - len(self._dq))

    def _answer(self) -> str:
        return self._answers.readline().decode(errors="replace").strip()

    def _pass_on(self, sync: bool = False) -> None:
        with self._write_lock:
            dq = self._dq
            pack = RECORD.pack
            out = []
            while True:
                try:
                    t, arb_id, data, rx = dq.popleft()
                except IndexError:
                    break
                out.append(pack(t, arb_id, rx, len(data), data))
            if sync:
                out.append(pack(0.0, 0, 0, SYNC, b""))
            if not out or self._pipe.closed:
                self.lost += len(out) - sync
                return
            try:
                self._pipe.write(b"".join(out))
                self._pipe.flush()
            except (BrokenPipeError, OSError, ValueError):
                self.lost += len(out) - sync
                if self.lost == len(out) - sync:
                    log.warning("bus log %s: the writer process has gone; frames are lost", self.path)
                return
            self.written += len(out) - sync
            if sync:
                self._answer()

    def _run(self) -> None:
        while not self._stop.wait(self._flush_s):
            self._pass_on()

    def flush(self) -> None:
        """Pass on what is queued now and wait until it is in the file (from any thread but the port's)."""
        if not self._closed:
            self._pass_on(sync=True)

    def close(self) -> None:
        """Write everything still queued and close the file; logs the frames dropped, if any."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._thread.join()
        self._pass_on()
        with contextlib.suppress(OSError):
            self._pipe.close()
        done = self._answer()  # "DONE <n>": what the writer wrote
        self._proc.wait(_START_TIMEOUT_S)
        if done.startswith("DONE "):
            self.written = int(done.split()[1])
        if self.dropped:
            log.warning("bus log %s: %d frames dropped (the writer fell behind)", self.path, self.dropped)


def _write_main(path: str, channel: str) -> int:
    """The writer process: records from stdin to ``path`` with python-can's logger for its suffix."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop (it closes the pipe)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    out = sys.stdout
    try:
        writer = can.Logger(path)
    except ValueError as e:  # python-can: unknown suffix
        print(f"ERROR {e}", file=out, flush=True)
        return 2
    except OSError as e:
        print(f"ERROR {e.strerror or e}", file=out, flush=True)
        return 2
    print("READY", file=out, flush=True)
    stdin = sys.stdin.fileno()
    size = RECORD.size
    n = 0
    rest = b""
    file = getattr(writer, "file", None)
    try:
        while True:
            chunk = os.read(stdin, size * 512)
            if not chunk:
                break
            buf = rest + chunk
            whole = len(buf) - len(buf) % size
            for t, arb_id, rx, dlc, data in RECORD.iter_unpack(buf[:whole]):
                if dlc == SYNC:
                    if file is not None:
                        file.flush()
                    print(f"SYNC {n}", file=out, flush=True)
                    continue
                writer.on_message_received(
                    can.Message(
                        timestamp=t,
                        arbitration_id=arb_id,
                        data=data[:dlc],
                        is_extended_id=False,
                        is_rx=bool(rx),
                        channel=channel,
                    )
                )
                n += 1
            rest = buf[whole:]
            if file is not None:
                file.flush()
    finally:
        writer.stop()
        print(f"DONE {n}", file=out, flush=True)
    return 0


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
    ap.add_argument("--write", action="store_true", help=argparse.SUPPRESS)  # BusLog's writer process
    ap.add_argument("--channel", default="can0", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.write:
        return _write_main(args.file, args.channel)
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
