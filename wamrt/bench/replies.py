"""``wamrt bench --target replies``: how fast the emulator answers a position request in the live stack, and
what made the slow answers slow.

The whole system runs as ``make run`` runs it (:class:`dashboard.demo.DemoStack`: daemon, emulator with its
Zenoh API, and with ``--dashboard`` the dashboard with a headless Chromium showing it), cyclictest beside it
on every CPU as the machine's floor, and :mod:`wamrt.stall_monitor` placing the machine's stalls on the
clock. The emulator records every GET P (:mod:`sim_backend.reply_timing`, ``--reply-log``):

- latency = reply out - request in (the kernel's receive stamp), us, less the emulated bus's own 375 us when
  the emulator paces its replies as a 1 Mbit/s bus would: what a real puck adds in microseconds;
- each reply slower than ``SLOW_US`` is attributed to what overlapped its wait, in this order: the
  ``machine`` (a stall monitor's sleeper woke late within ``STALL_MARGIN_S``: nothing ran), a
  ``collection``, a ``physics`` step, the API's ``publication``; ``other`` when none did (another thread of
  the process, Zenoh's own threads, the kernel).

The daemon's own counters over the same window (its ``state`` telemetry): incomplete cycles (a reply missed
the deadline) and late cycles (the loop woke late), as a fraction of cycles.
"""

from __future__ import annotations

import contextlib
import json
import math
import shutil
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from wamrt.config import ProcessConfig, load_config
from wamrt.settings import replace
from wamrt.stall_monitor import (
    IRREGULAR_STALL_MARGIN_S,
    IRREGULAR_STALL_MIN_S,
    STALL_US,
    StallMonitor,
    irregular_attribution,
    stall_intervals,
)

SLOW_US = 200.0
"""A reply slower than this (request in -> reply out, us) is attributed to a cause (the issue's p99.9)."""
STALL_MARGIN_S = 0.001
"""A stall of the machine (``wamrt.stall_monitor``: a sleeper on some CPU woke late) within this long
of a slow reply's wait makes the reply the machine's: the sleeper's lateness is known to its own wake-up
jitter, and a reply's wait can begin just before the stall that holds it up is seen."""
CAUSES = ("machine", "collection", "physics", "publication", "other")


def _overlaps(iv: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """For each [t0, t1]: does any interval [start, end] of ``iv`` (sorted by start) overlap it."""
    if iv.size == 0:
        return np.zeros(t0.shape, dtype=bool)
    starts, ends = iv[:, 0], np.maximum.accumulate(iv[:, 1])
    # the last interval starting before t1: with the running max of ends, any overlap shows there
    i = np.searchsorted(starts, t1, side="right") - 1
    ok = i >= 0
    out = np.zeros(t0.shape, dtype=bool)
    out[ok] = ends[i[ok]] >= t0[ok]
    return out


def attribute(
    requests: np.ndarray,
    intervals: dict[str, np.ndarray],
    stalls: np.ndarray | None,
    slow_us: float = SLOW_US,
) -> dict[str, Any]:
    """The latency distribution of ``requests`` ((n, 3): t_in, t_read, t_out, s) and the slow replies'
    causes (module docstring). ``intervals``: kind -> (m, 2) [start, end] s; ``stalls``: (k, 2) [start,
    end] s (same clock) of the machine's stalls, None without a stall monitor.

    Keys: ``replies``; ``latency_us``, ``wake_us`` (in -> read), ``answer_us`` (read -> out) {p50, p99,
    p999, max}; ``latency_outside_stalls_us`` (the replies not attributed to the machine); ``slow`` (count
    over ``slow_us``) and ``slow_by_cause`` {cause: count}."""
    r = requests[np.isfinite(requests).all(axis=1)] if requests.size else np.zeros((0, 3))
    lat = (r[:, 2] - r[:, 0]) * 1e6
    slow = lat > slow_us
    t0, t1 = r[slow, 0], r[slow, 2]
    cause = np.full(t0.shape, "other", dtype=object)
    unassigned = np.ones(t0.shape, dtype=bool)
    machine = np.zeros(r.shape[0], dtype=bool)
    if stalls is not None and stalls.size:
        sv = stalls[np.argsort(stalls[:, 0], kind="stable")]
        hit = _overlaps(sv, t0 - STALL_MARGIN_S, t1 + STALL_MARGIN_S)
        cause[hit] = "machine"
        unassigned &= ~hit
        machine[np.flatnonzero(slow)[hit]] = True
    for kind in ("collection", "physics", "publication"):
        iv = intervals.get(kind, np.zeros((0, 2)))
        iv = iv[np.isfinite(iv).all(axis=1)] if iv.size else np.zeros((0, 2))
        iv = iv[np.argsort(iv[:, 0], kind="stable")]
        hit = unassigned & _overlaps(iv, t0, t1)
        cause[hit] = kind
        unassigned &= ~hit

    def pcts(v: np.ndarray) -> dict[str, float]:
        if v.size == 0:
            return {k: float("nan") for k in ("p50", "p99", "p999", "max")}
        q = np.percentile(v, [50, 99, 99.9, 100])
        return {k: round(float(x), 1) for k, x in zip(("p50", "p99", "p999", "max"), q, strict=True)}

    return {
        "replies": int(r.shape[0]),
        "latency_us": pcts(lat),
        "latency_outside_stalls_us": pcts(lat[~machine]),
        "wake_us": pcts((r[:, 1] - r[:, 0]) * 1e6),
        "answer_us": pcts((r[:, 2] - r[:, 1]) * 1e6),
        "slow_us": slow_us,
        "slow": int(slow.sum()),
        "slow_by_cause": {c: int((cause == c).sum()) for c in CAUSES},
    }


def load_reply_log(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The emulator's ``--reply-log`` file: (requests, intervals by kind)."""
    with np.load(path) as z:
        return z["requests"], {k: z[k] for k in z.files if k != "requests"}


def daemon_figures(
    states: list[dict[str, Any]], rate_hz: float, stalls: list[tuple[float, float]] | None
) -> dict[str, Any]:
    """The daemon's incomplete and late cycles over the active ``state`` samples ``states`` (in order):
    ``daemon`` (the counters' increments from the first sample to the last, and the cycles between them: their
    ``t_cycle`` times ``rate_hz``), ``held_plus_late_fraction``; with the machine's ``stalls`` ([start, end],
    CLOCK_MONOTONIC s) also ``daemon_irregular`` (:func:`wamrt.stall_monitor.irregular_attribution`) and
    ``held_plus_late_outside_stalls_fraction``."""
    if len(states) < 2:
        return {"daemon": {}, "held_plus_late_fraction": math.nan}
    a, b = states[0]["loop"], states[-1]["loop"]
    d = {k: float(b[k] - a[k]) for k in ("incomplete_cycles", "late_cycles", "overruns")}
    cycles = max(1.0, round((float(states[-1]["t_cycle"]) - float(states[0]["t_cycle"])) * rate_hz))
    d["cycles"] = cycles
    out: dict[str, Any] = {
        "daemon": d,
        "held_plus_late_fraction": (d["incomplete_cycles"] + d["late_cycles"]) / cycles,
    }
    if stalls is not None:
        split = irregular_attribution(states, stalls)
        out["daemon_irregular"] = split
        out["held_plus_late_outside_stalls_fraction"] = split["irregular_other"] / cycles
    return out


class _StateSamples:
    """The daemon's active ``state`` telemetry samples while recording."""

    def __init__(self, session: Any, arm: str) -> None:
        self.recording = False
        self.states: list[dict[str, Any]] = []
        self._sub = session.declare_subscriber(f"wam/{arm}/state", self._on)

    def _on(self, sample: Any) -> None:
        if not self.recording:
            return
        try:
            m = json.loads(sample.payload.to_bytes())
        except ValueError:
            return
        if m.get("mode") == "active":
            self.states.append(m)

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self._sub.undeclare()


def _open_browser(url: str, stop: threading.Event, ready: threading.Event) -> None:
    """A headless Chromium showing the dashboard until ``stop`` (the thread's body)."""
    from playwright.sync_api import sync_playwright

    from wamrt.bench.dashboard import CHROMIUM_ARGS, chromium_executable

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_executable(), args=CHROMIUM_ARGS)
        try:
            page = browser.new_page()
            page.goto(url)
            ready.set()
            while not stop.is_set():
                page.wait_for_timeout(200)
        finally:
            browser.close()


def run_replies_bench(
    rate_hz: float = 500.0,
    duration_s: float = 40.0,
    config: ProcessConfig | None = None,
    dashboard: bool = False,
    with_cyclictest: bool = True,
    progress: Any = None,
    keep: str | Path | None = None,
    settle_s: float = 1.0,
) -> dict[str, Any]:
    """The live stack for ``duration_s`` s after activation at ``rate_hz``; see the module docstring.
    ``keep``: copy the emulator's reply log there (``.npz``, :func:`load_reply_log`); ``settle_s``: the
    recording begins this long after activation."""
    from dashboard.demo import DemoStack, free_port
    from wamrt.bench.loop import parse_cyclictest_histogram, run_cyclictest

    say = progress or (lambda s: None)
    cfg = config or load_config(None)
    result: dict[str, Any] = {"rate_hz": rate_hz, "duration_s": duration_s, "dashboard": dashboard}
    with tempfile.TemporaryDirectory(prefix="wamrt-replies-") as tmp:
        log_path = Path(tmp) / "replies.npz"
        cfg = replace(cfg, auth=replace(cfg.auth, token_file=str(Path(tmp) / "token")))
        stack = DemoStack(
            cfg,
            bus="udp_multicast",
            rate_hz=rate_hz,
            port=free_port(),
            zenoh_port=free_port(),
            workdir=Path(tmp),
            dashboard=dashboard,
            emulator_args=("--reply-log", str(log_path)),
        )
        stop_browser, browser_ready = threading.Event(), threading.Event()
        browser: threading.Thread | None = None
        samples: _StateSamples | None = None
        cyc_out: str | None = None
        stall_log: dict[int, list[tuple[float, float]]] | None = None
        monitor: StallMonitor | None = None
        try:
            stack.start()
            samples = _StateSamples(stack.session, stack.cfg_client.zenoh.arm)
            if dashboard:
                if not stack.wait_dashboard(60.0):
                    raise RuntimeError(f"the dashboard did not come up:\n{stack.log_tail('dashboard')}")
                browser = threading.Thread(
                    target=_open_browser, args=(stack.url, stop_browser, browser_ready), daemon=True
                )
                browser.start()
                browser_ready.wait(60.0)
            say("waiting for the daemon, then the pendant's activate")
            mode = stack.activate(90.0)
            if mode != "active":
                raise RuntimeError(f"the arm did not become active: {mode}\n{stack.log_tail('daemon')}")
            time.sleep(settle_s)
            t0 = time.monotonic()
            samples.recording = True
            # One thread per CPU, above the daemon's loop (a thread at the loop's priority on the loop's CPU
            # would wait out its busy-polling and count that as the machine's)
            cyc = (
                run_cyclictest(duration_s, round(1e6 / rate_hz), -1, priority=99, every_cpu=True)
                if with_cyclictest
                else None
            )
            monitor = StallMonitor(duration_s + 1.0, 1.0 / rate_hz) if with_cyclictest else None
            say(f"recording {duration_s:.0f} s")
            t_end = t0 + duration_s
            while time.monotonic() < t_end:
                dead = stack.dead()
                if dead is not None:
                    raise RuntimeError(f"the {dead} exited:\n{stack.log_tail(dead)}")
                time.sleep(0.2)
            samples.recording = False
            t1 = time.monotonic()
            if cyc is not None:
                cyc_out = cyc.finish(timeout=30.0)
            if monitor is not None:
                stall_log = monitor.finish(timeout=30.0)
            st = stack.status()
            result["mode_at_end"] = st.get("mode")
            result["fault"] = st.get("fault")
            if result["fault"]:
                result["fault_lines"] = fault_lines(
                    {
                        name: stack.log_path(name).read_text(errors="replace")
                        for name in ("emulator", "daemon")
                        if stack.log_path(name).exists()
                    }
                )
        finally:
            stop_browser.set()
            if browser is not None:
                browser.join(10.0)
            if samples is not None:
                samples.close()
            stack.stop()
        if not log_path.exists():
            raise RuntimeError(f"the emulator wrote no reply log:\n{stack.log_tail('emulator')}")
        requests, intervals = load_reply_log(log_path)
        if keep is not None:
            shutil.copyfile(log_path, keep)
    inside = (requests[:, 0] >= t0) & (requests[:, 0] <= t1)
    stalls = None
    if stall_log is not None:
        stalls = np.array(stall_intervals(stall_log), dtype=float).reshape(-1, 2)
        inside_s = (stalls[:, 0] >= t0) & (stalls[:, 0] <= t1)
        result["stalls"] = int(inside_s.sum())
        result["stall_cpus"] = len(stall_log)
    if cyc_out is not None:
        result["cyclictest_us"] = parse_cyclictest_histogram(cyc_out)
    result.update(attribute(requests[inside], intervals, stalls))
    states = sorted(samples.states, key=lambda m: m["seq"]) if samples is not None else []
    stall_list = stall_intervals(stall_log) if stall_log is not None else None
    result.update(daemon_figures(states, rate_hz, stall_list))
    return result


FAULT_LINES = 3
"""Log lines about a fault kept per process (:func:`fault_lines`)."""


def fault_lines(logs: dict[str, str], keep: int = FAULT_LINES) -> list[str]:
    """The last ``keep`` lines that mention a fault in each process's log text (by process name, in order),
    each prefixed with its name: the emulator's own report of a safety fault names the arm's speeds and how
    long ago the host last spoke, which tells a fast arm from a silent host."""
    out: list[str] = []
    for name, text in logs.items():
        hits = [ln.strip() for ln in text.splitlines() if "fault" in ln.lower()]
        out += [f"{name}: {ln}" for ln in hits[-keep:]]
    return out


def format_result(r: dict[str, Any]) -> str:
    """The bench's report, one figure per line."""

    def row(name: str, p: dict[str, float]) -> str:
        q = "  ".join(f"{k} {p[k]:7.1f}" for k in ("p50", "p99", "p999"))
        return f"{name:<34} {q}  max {p['max']:8.1f}"

    d = r.get("daemon", {})
    lines = [
        f"wamrt bench --target replies: {r['duration_s']:.0f} s at {r['rate_hz']:.0f} Hz, "
        f"dashboard {'open' if r['dashboard'] else 'closed'}, {r['replies']} position requests",
        row("request in -> reply out (us)", r["latency_us"]),
        row("  outside the machine's stalls", r["latency_outside_stalls_us"]),
        row("  in -> read (us)", r["wake_us"]),
        row("  read -> out (us)", r["answer_us"]),
        f"slower than {r['slow_us']:.0f} us: {r['slow']}  by cause: "
        + ", ".join(f"{k} {v}" for k, v in r["slow_by_cause"].items()),
        f"daemon: {d.get('cycles', float('nan')):.0f} cycles, "
        f"{d.get('incomplete_cycles', 0):.0f} incomplete, "
        f"{d.get('late_cycles', 0):.0f} late: {100 * r['held_plus_late_fraction']:.3f} % "
        f"(mode at end {r.get('mode_at_end')}, fault {r.get('fault')})",
    ]
    lines += [f"  {ln}" for ln in r.get("fault_lines", [])]
    split = r.get("daemon_irregular")
    if split:
        lines.append(
            f"  of them within {1e3 * IRREGULAR_STALL_MARGIN_S:.0f} ms of a stall of the machine of at least "
            f"{1e6 * IRREGULAR_STALL_MIN_S:.0f} us: {split['irregular_in_stalls']:.0f}; with none near: "
            f"{split['irregular_other']:.0f} ({100 * r['held_plus_late_outside_stalls_fraction']:.3f} %, "
            f"{split['incomplete_other']:.0f} incomplete)"
        )
    cyc = r.get("cyclictest_us")
    if cyc:
        lines.append(
            f"cyclictest (the machine's floor): p50 {cyc['p50']:.0f} p99 {cyc['p99']:.0f} "
            f"max {cyc['max']:.0f} us, "
            f"on every CPU; the stall monitor saw {r.get('stalls', 0)} wake-ups later than {STALL_US:.0f} us "
            f"on {r.get('stall_cpus', 0)} CPUs"
        )
    return "\n".join(lines)


def _us_or_ms(us: float) -> str:
    return f"{us:.0f} us" if us < 1000.0 else f"{us / 1000.0:.2f} ms"


def summary(r: dict[str, Any]) -> str:
    """One stored run in a line: rate and dashboard, the latency outside the machine's stalls (p99.9, max),
    the daemon's held + late cycles (and those with no stall near), and the fault at the end if any."""
    lat = r["latency_outside_stalls_us"]
    held = r["held_plus_late_fraction"]
    text = (
        f"{r['rate_hz']:.0f} Hz{' with the dashboard' if r['dashboard'] else ''}: p99.9 "
        f"{_us_or_ms(lat['p999'])}, max {_us_or_ms(lat['max'])}, held + late "
        + ("not counted (no active state)" if math.isnan(held) else f"{100 * held:.2f} %")
    )
    if "held_plus_late_outside_stalls_fraction" in r and not math.isnan(held):
        text += f" ({100 * r['held_plus_late_outside_stalls_fraction']:.2f} % with no stall near)"
    if r.get("fault"):
        text += f", ended in a fault: {r['fault']}"
    return text


def stored_sets(root: str | Path) -> list[tuple[str, list[dict[str, Any]]]]:
    """The stored runs under ``root`` (``wamrt bench --target replies --out ROOT/SET/NAME.json``), by set
    (folder name, in order), each set's runs in rate and dashboard order."""
    sets = []
    for d in sorted(p for p in Path(root).iterdir() if p.is_dir()):
        runs = [json.loads(f.read_text()) for f in d.glob("*.json")]
        runs.sort(key=lambda r: (r["rate_hz"], r["dashboard"]))
        sets.append((d.name, runs))
    return sets


def main(argv: list[str] | None = None) -> int:
    """``python -m wamrt.bench.replies DIR``: each stored set's runs, a line each (:func:`summary`)."""
    import sys

    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1 or not Path(args[0]).is_dir():
        print("usage: python -m wamrt.bench.replies DIR (a folder of SET/NAME.json runs)", file=sys.stderr)
        return 2
    for name, runs in stored_sets(args[0]):
        date = runs[0]["provenance"]["date"] if runs else "?"
        print(f"{name} ({date}): " + "; ".join(summary(r) for r in runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
