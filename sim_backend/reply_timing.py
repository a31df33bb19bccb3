"""Where the emulator's time goes while a position request waits for its answer (``--reply-log``).

Per GET P the pucks answered, three CLOCK_MONOTONIC instants (s): ``t_in``, the request's arrival in the
kernel (the socket's receive time stamp); ``t_read``, when the answering thread had it; ``t_out``, when the
last of the four replies had gone, less the emulated bus's own reply time when the emulator paces its answers
as a CAN bus would (``[emulator] bus_timing``): the latency is then the emulator's own. Beside them, what the
emulator's parts were doing, as intervals on the same clock: ``physics`` (a tick stepping the world),
``collection`` (the garbage collector, in whichever thread), ``publication`` (the Zenoh API reading the world
and publishing). ``wamrt bench --target replies`` reads the file and attributes each slow reply to what
overlapped its wait.

Fixed-size rings of float64, written by one thread each (the collector's callback may run in any thread, so
its ring is written under the GIL by a callback that does not allocate).
"""

from __future__ import annotations

import gc
import time
from pathlib import Path
from typing import Any

import numpy as np

KINDS = ("physics", "collection", "publication")
"""The emulator's activities recorded as intervals."""


class _Ring:
    """The last ``n`` rows of ``width`` float64 values."""

    def __init__(self, n: int, width: int) -> None:
        self.rows = np.full((n, width), np.nan)
        self.count = 0

    def add(self, *values: float) -> None:
        self.rows[self.count % self.rows.shape[0]] = values
        self.count += 1

    def ordered(self) -> np.ndarray:
        n = self.rows.shape[0]
        if self.count <= n:
            return self.rows[: self.count].copy()
        i = self.count % n
        return np.concatenate((self.rows[i:], self.rows[:i]))


class ReplyTiming:
    """The rings of one emulator run (module docstring); ``capacity`` rows each (2**17: 131 s at 1 kHz)."""

    def __init__(self, capacity: int = 1 << 17) -> None:
        self.requests = _Ring(capacity, 3)
        self.intervals = {k: _Ring(capacity, 2) for k in KINDS}
        self._gc_start = 0.0

    def request(self, t_in: float, t_read: float, t_out: float) -> None:
        """A GET P answered: its arrival (the kernel's receive stamp, as the arm places it on the clock:
        ``EmulatedArm.arrival``), read and replied (CLOCK_MONOTONIC s)."""
        self.requests.add(t_in, t_read, t_out)

    def interval(self, kind: str, t0: float, t1: float) -> None:
        """``kind`` (one of KINDS) ran from ``t0`` to ``t1`` (CLOCK_MONOTONIC s)."""
        self.intervals[kind].add(t0, t1)

    def watch_collections(self) -> None:
        """Record every garbage collection from now on (``gc.callbacks``)."""
        if self._on_gc not in gc.callbacks:
            gc.callbacks.append(self._on_gc)

    def unwatch_collections(self) -> None:
        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)

    def _on_gc(self, phase: str, info: dict[str, Any]) -> None:
        if phase == "start":
            self._gc_start = time.monotonic()
        else:
            self.intervals["collection"].add(self._gc_start, time.monotonic())

    def save(self, path: str | Path) -> None:
        """Write the rings (``.npz``: ``requests`` (n, 3) t_in, t_read, t_out; one (n, 2) array of
        [start, end] per kind), oldest first."""
        arrays: dict[str, Any] = {"requests": self.requests.ordered()}
        arrays.update({k: r.ordered() for k, r in self.intervals.items()})
        with open(path, "wb") as f:
            np.savez(f, **arrays)
