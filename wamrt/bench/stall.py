"""``wamrt bench --target stall``: the live stack through stalls of the emulator shorter than the daemon's
hold.

The whole system runs as ``make run`` runs it (:class:`dashboard.demo.DemoStack`, without the dashboard); with
the arm active on its task, the emulator process is stopped (SIGSTOP) for ``stall_ms`` and continued
(SIGCONT), ``repeats`` times, about every 1.3 s. A stall shorter than the daemon's hold (``[loop]
hold_cycles`` periods, 40 ms at 500 Hz) should cost the daemon the cycles it spans and nothing more: as many
held cycles as the stall's periods, no fault. Per stall: the stall's length as sent (ms), the daemon's held
cycles and skipped releases (a stall of the daemon too: those cycles do not run at all), from its state
telemetry 0.1 s before to 0.3 s after, and the fault it came with (none, or its reason,
``fault_per_stall``; the arm is then reset and activated again for the next stall).

What a critic reads: ``excess_held`` (held cycles beyond the stall's own periods: a slow recovery of the
emulator after it runs again), and ``faults`` (a stall the daemon's hold should have ridden out).
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from typing import Any

from wamrt.config import ProcessConfig, load_config
from wamrt.settings import replace

INTERVAL_S = 1.3
"""Between stalls, s: the arm back on its task, the paper's motion at a different phase each time."""
AFTER_S = 0.3
"""A stall's held cycles and fault are read this long after it, s."""


def held_per_stall(
    samples: list[tuple[float, int]], stalls: list[tuple[float, float]], after_s: float = AFTER_S
) -> list[int | None]:
    """A counter's rise across each stall (the daemon's incomplete cycles, or its skipped releases):
    ``samples`` (monotonic s, the count) in order, ``stalls`` (start, end) monotonic s; the rise from the
    last sample 0.1 s before a stall to the first ``after_s`` after its end (None: no sample on one side,
    or the count fell: a restart)."""
    out: list[int | None] = []
    for t0, t1 in stalls:
        before = [c for t, c in samples if t < t0 - 0.1]
        after = [c for t, c in samples if t > t1 + after_s]
        if not before or not after or after[0] < before[-1]:
            out.append(None)
        else:
            out.append(after[0] - before[-1])
    return out


def run_stall_bench(
    stall_ms: float = 30.0,
    repeats: int = 20,
    rate_hz: float = 500.0,
    config: ProcessConfig | None = None,
) -> dict[str, Any]:
    """Stall the live stack's emulator ``repeats`` times for ``stall_ms`` (module docstring)."""
    from dashboard.demo import DemoStack, free_port

    cfg = config or load_config(None)
    cfg = replace(cfg, loop=replace(cfg.loop, rate_hz=rate_hz))
    period_ms = 1e3 / rate_hz
    stack = DemoStack(cfg, bus="udp_multicast", port=free_port(), zenoh_port=free_port(), dashboard=False)
    samples: list[tuple[float, int]] = []
    skipped: list[tuple[float, int]] = []
    lock = threading.Lock()

    def on_state(sample: Any) -> None:
        m = json.loads(sample.payload.to_bytes())
        loop = m.get("loop") or {}
        if "incomplete_cycles" in loop:
            with lock:
                now = time.monotonic()
                samples.append((now, int(loop["incomplete_cycles"])))
                skipped.append((now, int(loop.get("overruns", 0))))

    stalls: list[tuple[float, float]] = []
    faults: list[str | None] = []
    stack.start()
    try:
        mode = stack.activate(90.0)
        if mode != "active":
            raise RuntimeError(f"the arm did not come up: {mode}")
        sub = stack.session.declare_subscriber(f"wam/{stack.cfg_client.zenoh.arm}/state", on_state)
        pid = stack.procs["emulator"].pid
        try:
            for _ in range(repeats):
                time.sleep(INTERVAL_S)
                t0 = time.monotonic()
                os.kill(pid, signal.SIGSTOP)
                time.sleep(stall_ms * 1e-3)
                os.kill(pid, signal.SIGCONT)
                stalls.append((t0, time.monotonic()))
                time.sleep(AFTER_S + 0.05)
                st = stack.status()
                fault = st.get("fault") if st.get("mode") == "fault" else None
                faults.append(fault)
                if fault is not None and stack.activate(90.0) != "active":
                    break
        finally:
            sub.undeclare()
    finally:
        stack.stop()
        stack.cleanup()
    with lock:
        held = held_per_stall(list(samples), stalls)
        missed = held_per_stall(list(skipped), stalls)
    lengths = [round(1e3 * (t1 - t0), 2) for t0, t1 in stalls]
    excess = [
        None if h is None else max(0, h - round(ms / period_ms)) for h, ms in zip(held, lengths, strict=True)
    ]
    known = [e for e in excess if e is not None]
    return {
        "rate_hz": rate_hz,
        "hold_cycles": cfg.loop.hold_cycles,
        "stall_ms": stall_ms,
        "stalls": len(stalls),
        "stall_ms_sent": lengths,
        "held_cycles": held,
        "skipped_releases": missed,
        "excess_held": excess,
        "excess_held_max": max(known) if known else None,
        "fault_per_stall": faults,
        "faults": sum(1 for f in faults if f is not None),
        "fault_reasons": [f for f in faults if f is not None],
    }


def format_result(r: dict[str, Any]) -> str:
    """The bench's figures as lines."""
    known = [e for e in r["excess_held"] if e is not None]
    lines = [
        f"{r['stalls']} stalls of the emulator of {r['stall_ms']:g} ms at {r['rate_hz']:g} Hz "
        f"(hold {r['hold_cycles']} cycles); sent as {min(r['stall_ms_sent'], default=0):.1f}-"
        f"{max(r['stall_ms_sent'], default=0):.1f} ms",
        f"held cycles beyond the stall's own periods: max {r['excess_held_max']}, "
        f"more than 2 in {sum(1 for e in known if e > 2)} of {len(known)}",
        f"faults: {r['faults']}" + (f" ({'; '.join(r['fault_reasons'])})" if r["fault_reasons"] else ""),
    ]
    return "\n".join(lines)
