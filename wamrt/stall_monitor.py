"""When the machine itself stalled, on the benches' clock: one sleeper per CPU, pinned, at SCHED_FIFO 99.

cyclictest measures how late a sleeping thread wakes, but prints no times: its threads start tens of ms after
it is spawned and it exits tens of ms after its last wake-up (measured here), so its samples cannot be placed
on CLOCK_MONOTONIC closely enough to say which slow reply a stall caused. These sleepers record the time of
every late wake-up themselves. A Python sleeper wakes some 10-30 us later than cyclictest's C one; stalls are
counted from ``STALL_US`` up, well above that.

Each sleeper is a process of its own (threads of one interpreter would wait for each other's lock and count
it as a stall).

:func:`irregular_attribution` is the one rule that says which of the daemon's incomplete and late cycles
(its ``state`` telemetry's counters) came with such a stall: ``wamrt fidelity`` and ``wamrt bench --target
replies`` both report by it.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

STALL_US = 100.0
"""A wake-up later than this (us) is a stall of the machine."""

_SLEEPER = """
import gc, json, os, sys, time
cpu, interval = int(sys.argv[1]), float(sys.argv[2])
duration, threshold = float(sys.argv[3]), float(sys.argv[4])
try:
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(99))
except OSError:
    pass
gc.disable()
mono, sleep = time.monotonic, time.sleep
stalls = []
wakes = 0
t = mono()
end = t + duration
while t < end:
    t += interval
    d = t - mono()
    if d > 0.0:
        sleep(d)
    late = mono() - t
    wakes += 1
    if late > threshold:
        stalls.append((t, late))
print(json.dumps({"cpu": cpu, "wakes": wakes, "stalls": stalls}))
"""


class StallMonitor:
    """Sleepers on every CPU this process may use, for ``duration_s`` s from now, waking every
    ``interval_s``; :meth:`finish` returns the stalls."""

    def __init__(self, duration_s: float, interval_s: float = 0.001, stall_us: float = STALL_US) -> None:
        self.cpus = sorted(os.sched_getaffinity(0))
        self._procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    _SLEEPER,
                    str(c),
                    str(interval_s),
                    str(duration_s),
                    str(stall_us * 1e-6),
                ],
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
            for c in self.cpus
        ]

    def finish(self, timeout: float) -> dict[int, list[tuple[float, float]]]:
        """Per CPU: (CLOCK_MONOTONIC s the wake-up was due, how late it came, s) of every stall; a sleeper
        that did not report is left out."""
        out: dict[int, list[tuple[float, float]]] = {}
        t_end = time.monotonic() + timeout
        for p in self._procs:
            try:
                text, _ = p.communicate(timeout=max(0.1, t_end - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.communicate()
                continue
            try:
                rep = json.loads(text)
            except ValueError:
                continue
            out[int(rep["cpu"])] = [(float(a), float(b)) for a, b in rep["stalls"]]
        return out


def stall_intervals(stalls: dict[int, list[tuple[float, float]]]) -> list[tuple[float, float]]:
    """Every stall as the interval the machine did not run the sleeper: [due, due + late] (s)."""
    return sorted((t, t + late) for per_cpu in stalls.values() for t, late in per_cpu)


IRREGULAR_STALL_MIN_S = 200e-6
"""A machine stall at least this long (s) can make a cycle late or incomplete: the daemon's reply window
(800 us) less the bus's 375 us, about half of it."""

IRREGULAR_STALL_MARGIN_S = 0.005
"""A stall this close (s) before or after a telemetry window counts for the irregular cycles in it."""


def irregular_attribution(
    states: list[dict[str, Any]],
    stalls: list[tuple[float, float]],
    min_s: float = IRREGULAR_STALL_MIN_S,
    margin_s: float = IRREGULAR_STALL_MARGIN_S,
) -> dict[str, float]:
    """The run's incomplete and late cycles split by whether the machine stalled (``stall_monitor``
    intervals [start, end], CLOCK_MONOTONIC s, at least ``min_s`` long) within ``margin_s`` of the telemetry
    window they were counted in: between two consecutive active state samples (``t_cycle``), the difference
    of their cumulative counters. :data:`ATTRIBUTION_KEYS` (cycles): incomplete plus late, and incomplete
    alone (the position replies that did not come), each in a stall's window or not."""
    long = [(a, b) for a, b in stalls if b - a >= min_s]
    out = dict.fromkeys(ATTRIBUTION_KEYS, 0.0)
    prev: dict[str, Any] | None = None
    for m in states:
        if m.get("mode") != "active" or m.get("t_cycle") is None:
            prev = None
            continue
        if prev is not None:
            a, b = prev["loop"], m["loop"]
            held = float(b["incomplete_cycles"]) - float(a["incomplete_cycles"])
            late = float(b["late_cycles"]) - float(a["late_cycles"])
            if held + late > 0:
                t0, t1 = float(prev["t_cycle"]) - margin_s, float(m["t_cycle"]) + margin_s
                where = "in_stalls" if any(s1 >= t0 and s0 <= t1 for s0, s1 in long) else "other"
                out[f"irregular_{where}"] += held + late
                out[f"incomplete_{where}"] += held
        prev = m
    return out


ATTRIBUTION_KEYS = (
    "irregular_in_stalls",
    "irregular_other",
    "incomplete_in_stalls",
    "incomplete_other",
)
""":func:`irregular_attribution`'s counters: incomplete plus late cycles, and the incomplete ones alone."""
