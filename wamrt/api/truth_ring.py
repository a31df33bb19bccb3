"""Ground-truth records from the emulator's answering thread to its publisher process, in shared memory.

A Zenoh ``put`` from Python holds the interpreter for 0.3 ms typically and for several ms at times (measured
here: a thread putting 100 times a second stalled the process's other thread by up to 3.4 ms), so the
emulator publishes nothing itself: the thread that answers the bus appends a row per record to this ring (a
few microseconds, no lock, no system call) and ``wamrt.api.emulator_publisher``, a process of its own,
publishes ``sim/truth`` and ``sim/cycles`` from it.

Layout: a header of int64 (``[0]`` rows written, ``[1]`` stop flag) and ``slots`` rows of float64
``COLUMNS``. One writer; a row is complete before the count that covers it is stored (x86-64 keeps stores
in order), and a reader takes only rows that are at least ``MARGIN`` slots from being overwritten.
"""

from __future__ import annotations

import contextlib
from multiprocessing import shared_memory
from typing import Any

import numpy as np

COLUMNS = (
    "kind", "t_mono", "t", "q_1", "q_2", "qd_1", "qd_2", "x_1", "x_2", "xd_1", "xd_2", "f_1", "f_2",
    "tau_1", "tau_2", "penetration",
)  # fmt: skip
"""A record: ``kind`` (``CYCLE``: at a GET P the pucks answered; ``TICK``: a physics tick without
requests), its CLOCK_MONOTONIC time (s), then an emulator ``Truth``'s fields (SI units, world x-z)."""
CYCLE, TICK = 1.0, 0.0
_HEADER = 8
MARGIN = 64
"""Rows a reader leaves to the writer: fewer than ``slots - MARGIN`` behind, or the oldest are lost."""


class TruthRing:
    """The ring (module docstring): ``TruthRing(slots)`` creates it, ``TruthRing(name=...)`` attaches."""

    def __init__(self, slots: int = 8192, name: str | None = None) -> None:
        width = len(COLUMNS)
        if name is None:
            size = 8 * (_HEADER + slots * width)
            self._shm = shared_memory.SharedMemory(create=True, size=size)
            self._owner = True
        else:
            self._shm = shared_memory.SharedMemory(name=name)
            self._owner = False
            # Python < 3.13 registers an attached segment too, and unlinks it when this process ends
            with contextlib.suppress(Exception):
                from multiprocessing import resource_tracker

                resource_tracker.unregister("/" + self._shm.name, "shared_memory")
            slots = (self._shm.size // 8 - _HEADER) // width
        buf = self._shm.buf
        self._header = np.ndarray((_HEADER,), dtype=np.int64, buffer=buf)
        self._rows = np.ndarray((slots, width), dtype=np.float64, buffer=buf, offset=8 * _HEADER)
        if self._owner:
            self._header[:] = 0
        self.slots = slots
        self._read = int(self._header[0])

    @property
    def name(self) -> str:
        return self._shm.name

    # -- writer ----------------------------------------------------------------------------------------

    def write(self, kind: float, t_mono: float, tr: Any) -> None:
        """Append a record of an emulator ``Truth`` ``tr`` (the writer's thread only)."""
        n = int(self._header[0])
        q, qd, x, xd, f, tau = tr.q, tr.qd, tr.x, tr.xd, tr.f_contact, tr.tau_applied
        self._rows[n % self.slots] = (
            kind, t_mono, tr.t, q[0], q[1], qd[0], qd[1], x[0], x[1], xd[0], xd[1], f[0], f[1],
            tau[0], tau[1], tr.penetration,
        )  # fmt: skip
        self._header[0] = n + 1

    def stop(self) -> None:
        """Tell the reader to end."""
        self._header[1] = 1

    # -- reader ----------------------------------------------------------------------------------------

    @property
    def stopped(self) -> bool:
        return bool(self._header[1])

    def read_new(self) -> tuple[np.ndarray, int]:
        """The rows written since the last call (a copy, oldest first) and how many were lost (overwritten
        before this reader came to them)."""
        n = int(self._header[0])
        lost = 0
        first = self._read
        if n - first > self.slots - MARGIN:
            lost = n - (self.slots - MARGIN) - first
            first = n - (self.slots - MARGIN)
        idx = np.arange(first, n) % self.slots
        rows = self._rows[idx].copy()
        self._read = n
        return rows, lost

    def close(self) -> None:
        with contextlib.suppress(Exception):
            del self._header, self._rows
            self._shm.close()
            if self._owner:
                self._shm.unlink()
