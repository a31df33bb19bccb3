"""``wamrt bench``: the daemon's loop timing against the PyBullet emulator over udp_multicast between
processes, with cyclictest (Debian rt-tests) measured in the same run as the machine's floor.

Placement on a 2-core machine: the loop thread on CPU 0 (SCHED_FIFO 80 when permitted); the emulator and
cyclictest on CPU 1 (emulator SCHED_FIFO 70, cyclictest 80), so the floor is measured beside the loop, not
stolen from it. Period error = wake-up time - scheduled release (us). Compute = cycle time minus the time
spent waiting for the four position replies (us).
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import os
import re
import shutil
import statistics
import subprocess
import tempfile
import threading
import time
from array import array
from pathlib import Path
from typing import Any

from wamrt.bench.bus import PYBULLET_EMULATOR, FakeArmProcess
from wamrt.config import LoopSettings, ProcessConfig, TelemetrySettings, load_config
from wamrt.settings import replace
from wamrt.stats import percentiles

_QUANTILES = {"p50": 0.5, "p99": 0.99, "p999": 0.999, "max": 1.0}


def _pcts(values: list[float], keys: tuple[str, ...] = ("p50", "p99", "p999", "max")) -> dict[str, float]:
    return percentiles(values, {k: _QUANTILES[k] for k in keys})


class CyclictestRun:
    """A running cyclictest whose output goes to a temporary file, read by :meth:`finish`."""

    def __init__(self, cmd: list[str]) -> None:
        fd, path = tempfile.mkstemp(prefix="wamrt-cyclictest-", suffix=".txt")
        self._path = Path(path)
        with os.fdopen(fd, "w") as out:  # the child keeps its own copy of the descriptor
            self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.DEVNULL, text=True)

    def finish(self, timeout: float) -> str:
        """Wait for the run to end; its whole output."""
        try:
            self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(5)
        try:
            return self._path.read_text()
        finally:
            self._path.unlink(missing_ok=True)


def run_cyclictest(
    duration_s: float, interval_us: int, cpu: int, priority: int = 80, every_cpu: bool = False
) -> CyclictestRun | None:
    """cyclictest on ``cpu`` (-1: wherever the scheduler puts it) for ``duration_s``: a histogram (``-h``)
    and every sample (``-v``); None when it is not installed. ``every_cpu``: one thread pinned to each CPU
    instead (``-S``; thread k on CPU k), which sees a stall of either CPU, not only of the one it was on.

    Its output goes to a file, not a pipe: with ``-v`` its printer blocks on a full pipe that nobody reads
    during the run, falls more than its 16384-sample ring behind, and prints overwritten values (measured:
    late wake-ups repeating every 16.384 s at 1 kHz)."""
    exe = shutil.which("cyclictest")
    if exe is None:
        return None
    timing = [
        f"-p{priority}",
        f"-i{interval_us}",
        # -d0: every thread at the same interval (cyclictest's default spaces them 500 us apart), so that
        # sample k of any thread is k intervals from the start
        *(["-S", "-d0"] if every_cpu else [f"-a{cpu}"] if cpu >= 0 else []),
        f"-D{int(duration_s)}",
    ]
    return CyclictestRun([exe, "-q", "-m", *timing, "-h2000", "-v"])


def parse_cyclictest_samples(text: str, thread: int = 0) -> list[tuple[int, int]]:
    """(sample index, latency us) of ``thread`` from cyclictest's ``-v`` lines (``<thread>: <index>:
    <us>``)."""
    return [
        (int(m.group(1)), int(m.group(2)))
        for m in re.finditer(rf"^\s*{thread}:\s*(\d+):\s*(\d+)\s*$", text, flags=re.MULTILINE)
    ]


def missed_release_events(release_ns: list[int], period_ns: int) -> list[tuple[int, int]]:
    """(time ns, releases skipped) wherever consecutive executed releases are more than a period apart."""
    out = []
    for a, b in itertools.pairwise(release_ns):
        n = round((b - a) / period_ns) - 1
        if n > 0:
            out.append((a + period_ns, n))
    return out


def clusters(times_ns: list[int], counts: list[int], gap_ns: int = 1_000_000_000) -> list[tuple[int, int]]:
    """Events (sorted times) merged while less than ``gap_ns`` apart: (first time ns, summed count)."""
    out: list[tuple[int, int]] = []
    last = None
    for t, n in zip(times_ns, counts, strict=True):
        if last is not None and t - last < gap_ns:
            out[-1] = (out[-1][0], out[-1][1] + n)
        else:
            out.append((t, n))
        last = t
    return out


def misses_near(events: list[tuple[int, int]], late_ns: list[int], window_ns: int) -> int:
    """How many of the skipped releases in ``events`` lie within ``window_ns`` of a time in ``late_ns``
    (sorted): the loop's misses that coincide with a late wake-up of cyclictest on the other CPU."""
    hit = 0
    for t, n in events:
        i = bisect.bisect_left(late_ns, t - window_ns)
        if i < len(late_ns) and late_ns[i] <= t + window_ns:
            hit += n
    return hit


def parse_cyclictest_histogram(text: str, late_us: float | None = None) -> dict[str, float] | None:
    """p50/p99/max (us) from cyclictest's ``-h`` histogram output; with ``late_us``, also ``late_fraction``:
    the fraction of wake-ups later than that (the machine's floor for a loop's missed releases, with
    ``late_us`` half its period). Samples past the histogram's range (its overflows) count as late and
    above every percentile bucket."""
    counts: dict[int, int] = {}
    maximum = None
    overflows = 0
    for line in text.splitlines():
        # one count column per thread (``-S``: one per CPU), summed
        m = re.match(r"^(\d+)((?:\s+\d+)+)\s*$", line)
        if m:
            counts[int(m.group(1))] = counts.get(int(m.group(1)), 0) + sum(map(int, m.group(2).split()))
        m2 = re.match(r"^# Max Latencies:((?:\s+\d+)+)", line)
        if m2:
            maximum = float(max(map(int, m2.group(1).split())))
        m3 = re.match(r"^# Histogram Overflows:((?:\s+\d+)+)", line)
        if m3:
            overflows += sum(map(int, m3.group(1).split()))
    total = sum(counts.values()) + overflows
    if total == 0:
        return None
    top = maximum if maximum is not None else float(max(counts, default=0))

    def pct(q: float) -> float:
        acc = 0
        for us in sorted(counts):
            acc += counts[us]
            if acc >= q * total:
                return float(us)
        return top  # in the overflows

    out = {"p50": pct(0.5), "p99": pct(0.99), "max": top}
    if late_us is not None:
        late = sum(n for us, n in counts.items() if us > late_us) + overflows
        out["late_fraction"] = late / total
    return out


def rss_mb() -> float:
    """Resident set size of this process (MB, from /proc/self/status; NaN where unavailable)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def _ring_values(ring: array, i0: int, i1: int) -> list[float]:
    n = len(ring)
    if i1 - i0 > n:
        i0 = i1 - n
    return [ring[i & (n - 1)] for i in range(i0, i1)]


def placement() -> tuple[int, int]:
    """(loop CPU, emulator and cyclictest CPU) of the benches: 0 and 1, or (-1, 0) on one CPU (no pinning
    of the loop)."""
    n_cpu = os.cpu_count() or 1
    return (0, 1) if n_cpu > 1 else (-1, 0)


def bench_emulator(cpu: int, port: int | None = None) -> FakeArmProcess:
    """The emulator process of the benches on udp_multicast: pinned to ``cpu`` at SCHED_FIFO 70 (when
    permitted), on ``port`` (None: a fresh one)."""
    rt = ("--cpu", str(cpu), "--priority", "70")
    return FakeArmProcess("udp_multicast", port=port, module=PYBULLET_EMULATOR, extra_args=rt)


def run_loop_bench(
    rate_hz: float = 1000.0,
    duration_s: float = 60.0,
    telemetry_hz: float | None = None,
    config: ProcessConfig | None = None,
    with_cyclictest: bool = True,
    on_daemon: Any = None,
    reply_timeout_us: float | None = None,
    soak: bool = False,
    progress: Any = None,
) -> dict[str, Any]:
    """Start the emulator process, bring the daemon up and activate the arm, then run ``duration_s`` and
    report the loop's timing. ``telemetry_hz``: publish rate of the telemetry consumer (None: loop default).
    ``on_daemon(daemon)`` is called once the arm is active (e.g. to attach a telemetry publisher).
    ``reply_timeout_us``: the position-reply deadline (None: the configured one, at most 60 % of a period).
    ``soak``: also sample the daemon's resident memory (``rss_mb``) every 10 s (start, end, growth, max);
    ``progress(text)`` gets a line per sample.

    Output keys: ``rate_hz``, ``cycles``, ``period_error_us`` {p50, p99,
    p999, max}, ``compute_us`` {p50, p99, max}, ``overruns``, ``missed_cycles``, ``cyclictest_us`` {p50,
    p99, max} or null; extras: ``compute_parts_us`` (p50 and p99 of the compute's parts: ``read``, the
    driver's GET P and replies; ``decide``, observer, compensator and controller; ``send``, the torque
    frame), ``hot_path`` (compiled or interpreted, :mod:`wamrt.native`), ``rtt_us``
    (GET P -> fourth reply), ``incomplete_cycles`` (incomplete readings), the host's reply counters,
    ``mode_at_end``, ``fault`` and the placement."""
    from wamrt.rt.realtime import keep_off_cpu, raise_helper_priority
    from wamrt.rt.service import make_daemon

    cfg = config or load_config(None)
    loop_cpu, other_cpu = placement()
    timeout_us = (
        reply_timeout_us if reply_timeout_us is not None else min(cfg.loop.reply_timeout_us, 0.6e6 / rate_hz)
    )
    cfg = replace(
        cfg,
        loop=replace(cfg.loop, rate_hz=rate_hz, cpu=loop_cpu, reply_timeout_us=timeout_us),
        telemetry=TelemetrySettings(rate_hz=telemetry_hz or min(cfg.telemetry.rate_hz, rate_hz)),
        bus=replace(cfg.bus, interface="udp_multicast"),
        # The loop's compute figure includes the torque compensator (the daemon's default runs without).
        daemon=replace(cfg.daemon, compensator=cfg.daemon.compensator or "default"),
    )
    emu = bench_emulator(other_cpu)
    # As ``wamrt daemon`` does: this thread (and what it starts: telemetry, subscribers) off the loop's CPU,
    # at the helper threads' priority.
    affinity, _ = keep_off_cpu(loop_cpu)
    nice = os.getpriority(os.PRIO_PROCESS, 0)
    raise_helper_priority()
    daemon = make_daemon(cfg, bus_port=emu.port)
    daemon.rings.resize(int(rate_hz * (duration_s + 5)))
    # Snapshots go where ``wamrt daemon``'s default (process) publisher has the loop write them: a
    # shared-memory ring, never a wake-up of another thread. Nobody reads it here; ``on_daemon`` may attach
    # a real publisher, which brings its own ring.
    from wamrt.api.shm_ring import RingWriter

    ring = RingWriter(4096)
    daemon.telemetry = ring
    result: dict[str, Any] = {"rate_hz": rate_hz, "duration_s": duration_s, "bus": "udp_multicast"}
    rss: list[float] = []
    try:
        daemon.start()
        t0 = time.monotonic()
        while daemon.mode == "disconnected" and time.monotonic() - t0 < 15.0:
            time.sleep(0.05)
        if daemon.mode == "disconnected":
            raise RuntimeError("the daemon could not start up against the emulator")
        emu.press("activate")
        while daemon.mode != "active" and time.monotonic() - t0 < 20.0:
            time.sleep(0.01)
        if on_daemon is not None:
            on_daemon(daemon)
        drain_stop = threading.Event()

        def drain() -> None:  # the event consumer: keeps the queue moving as the daemon's API would
            while not drain_stop.is_set():
                daemon.events.get_all(0.1)

        threading.Thread(target=drain, daemon=True).start()
        time.sleep(0.5)  # settle (first contact transients, lazy allocations)
        cyc_t0_ns = time.monotonic_ns()
        cyc = run_cyclictest(duration_s, round(1e6 / rate_hz), other_cpu) if with_cyclictest else None
        link = daemon.driver
        stats0 = dict(getattr(link, "stats", {}))
        overruns0, cycles0, held0 = (
            daemon.counters.overruns,
            daemon.cycles,
            daemon.supervisor.incomplete_cycles,
        )
        ring0 = daemon.rings.recorded
        t_end = time.monotonic() + duration_s
        if soak:
            rss.append(rss_mb())
            if progress is not None:
                progress(f"t=0 s rss {rss[-1]:.1f} MB mode {daemon.mode}")
            while (left := t_end - time.monotonic()) > 0.0:
                time.sleep(min(10.0, left))
                rss.append(rss_mb())
                if progress is not None:
                    el = duration_s - max(0.0, t_end - time.monotonic())
                    progress(f"t={el:.0f} s rss {rss[-1]:.1f} MB mode {daemon.mode} {daemon.fault}")
        else:
            time.sleep(duration_s)
        ring1 = daemon.rings.recorded
        cycles = daemon.cycles - cycles0
        overruns = daemon.counters.overruns - overruns0
        held = daemon.supervisor.incomplete_cycles - held0
        stats1 = dict(getattr(link, "stats", {}))
        drain_stop.set()
        faults = daemon.fault
        fault_at = daemon.fault_at if faults else 0.0  # the bench's daemon runs on time.monotonic
        mode = daemon.mode
    finally:
        daemon.stop()
        with contextlib.suppress(OSError):
            os.sched_setaffinity(0, affinity)
        with contextlib.suppress(OSError):
            os.setpriority(os.PRIO_PROCESS, 0, nice)
        emu_stats: dict[str, Any] = {}
        with contextlib.suppress(Exception):
            emu_stats = emu.stats()
        emu.close()
        ring.close()
    pe = _ring_values(daemon.rings.period_err_us, ring0, ring1)
    ct = _ring_values(daemon.rings.compute_us, ring0, ring1)
    rd = _ring_values(daemon.rings.read_us, ring0, ring1)
    dc = _ring_values(daemon.rings.decide_us, ring0, ring1)
    rtt = [v for v in _ring_values(daemon.rings.rtt_us, ring0, ring1) if v == v]
    period_ns = round(1e9 / rate_hz)
    miss_events = missed_release_events(
        [int(v) for v in _ring_values(daemon.rings.release_ns, ring0, ring1)], period_ns
    )
    n_rel = cycles + overruns
    result.update(
        cycles=cycles,
        period_error_us=_pcts(pe),
        compute_us=_pcts(ct, ("p50", "p99", "max")),
        compute_parts_us={
            f"{part}_{k}": v
            for part, values in (
                ("read", rd),
                ("decide", dc),
                ("send", [c - r - d for c, r, d in zip(ct, rd, dc, strict=True)]),
            )
            for k, v in _pcts(values, ("p50", "p99")).items()
        },
        overruns=overruns,
        missed_cycles=overruns,
        missed_fraction=overruns / max(1, n_rel),
        incomplete_cycles=held,
        incomplete_fraction=held / max(1, cycles),
        rtt_us=_pcts(rtt, ("p50", "p99", "p999", "max")),
        reply_timeout_us=timeout_us,
        complete_fraction=len(rtt) / max(1, len(ct)),
        replies={k: stats1.get(k, 0) - stats0.get(k, 0) for k in stats1},
        mode_at_end=mode,
        fault=faults,
        placement={
            "loop_cpu": loop_cpu,
            "emulator_cpu": other_cpu,
            "cyclictest_cpu": other_cpu,
            "loop_scheduler_warnings": daemon.warnings,
        },
        emulator_errors=emu_stats.get("errors"),
        host_errors=dict(daemon.driver.errors) if daemon.driver is not None else None,
    )
    if soak:
        result["rss_mb"] = {
            "start": rss[0] if rss else float("nan"),
            "end": rss[-1] if rss else float("nan"),
            "max": max(rss) if rss else float("nan"),
            "growth": (rss[-1] - rss[0]) if rss else float("nan"),
            "samples": rss,
        }
    cyclic = None
    cyc_out: str | None = None
    if with_cyclictest and cyc is not None:
        cyc_out = cyc.finish(timeout=duration_s + 30)
        cyclic = parse_cyclictest_histogram(cyc_out, late_us=0.5e6 / rate_hz)
    if cyclic is not None:
        # Wake-ups later than half a period: what a loop on this machine would count as missed releases.
        result["cyclictest_late_fraction"] = cyclic.pop("late_fraction")
    result.update(stall_attribution(miss_events, cyc_out if cyclic is not None else None, cyc_t0_ns, rate_hz))
    result["fault_at_s"] = round(fault_at - cyc_t0_ns / 1e9, 3) if fault_at else None
    result["cyclictest_us"] = cyclic
    if cyclic is not None and cyclic["p99"] > 0:
        result["period_error_p99_over_cyclictest_p99"] = result["period_error_us"]["p99"] / cyclic["p99"]
    result["mean_compute_us"] = statistics.fmean(ct) if ct else float("nan")
    from wamrt import native

    result["hot_path"] = native.describe()
    return result


STALL_WINDOW_S = 0.25
"""A loop miss within this of a cyclictest late wake-up counts as the machine's (cyclictest's start is
known only to a few ms, and a stall comes as a burst of late wake-ups over ~0.1-0.2 s)."""


def stall_attribution(
    miss_events: list[tuple[int, int]], cyclictest_out: str | None, cyc_t0_ns: int, rate_hz: float
) -> dict[str, Any]:
    """Where the loop's skipped releases were, and how many coincide with cyclictest's own late wake-ups
    (later than half a period, on the other CPU) in the same run. Times are s after cyclictest's start.

    Keys: ``missed_at_s`` [[t, releases skipped], ...] (merged within 1 s); ``cyclictest_late_at_s``
    [[t, late wake-ups, max us], ...] (merged within 1 s); ``missed_with_cyclictest_late``: skipped
    releases within ``STALL_WINDOW_S`` of one. The last two are null without cyclictest."""
    out: dict[str, Any] = {
        "missed_at_s": [
            [round((t - cyc_t0_ns) / 1e9, 3), n]
            for t, n in clusters([t for t, _ in miss_events], [n for _, n in miss_events])
        ],
        "cyclictest_late_at_s": None,
        "missed_with_cyclictest_late": None,
    }
    if cyclictest_out is None:
        return out
    interval_ns = round(1e9 / rate_hz)
    late = [(c, us) for c, us in parse_cyclictest_samples(cyclictest_out) if us > 0.5e6 / rate_hz]
    late_ns = [cyc_t0_ns + c * interval_ns for c, _ in late]
    groups = clusters(late_ns, [1] * len(late_ns))
    worst = []
    i = 0
    for _, n in groups:  # the groups cover ``late`` in order, n samples each
        worst.append(max(us for _, us in late[i : i + n]))
        i += n
    out["cyclictest_late_at_s"] = [
        [round((g0 - cyc_t0_ns) / 1e9, 3), n, w] for (g0, n), w in zip(groups, worst, strict=True)
    ]
    out["missed_with_cyclictest_late"] = misses_near(miss_events, late_ns, round(STALL_WINDOW_S * 1e9))
    return out


def loop_settings_for(rate_hz: float) -> LoopSettings:
    return LoopSettings(rate_hz=rate_hz)


def wait_until(cond: Any, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.002)
    return bool(cond())


def activate_arm(daemon: Any, emu: FakeArmProcess, timeout: float = 20.0) -> bool:
    """Press activate until the daemon runs active; a fault on the way (a stall of this VM can trip the
    emulated safety puck's 50 ms heartbeat) is reset and activation retried."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if daemon.mode == "fault":
            with contextlib.suppress(Exception):
                daemon.reset_fault()
        if daemon.mode == "idle":
            emu.press("activate")
        if wait_until(lambda: daemon.mode in ("active", "fault"), 2.0) and daemon.mode == "active":
            return True
    return False


def run_failover_bench(
    rate_hz: float = 500.0, repeats: int = 3, config: ProcessConfig | None = None
) -> dict[str, Any]:
    """Kill the emulator (SIGKILL, no goodbye on the bus) while the arm is active, ``repeats`` times.

    Each time: how long after the kill the daemon published its fault (``fault_latency_ms``; the daemon
    holds the last command for ``hold_cycles`` periods first), its reason, whether the loop kept cycling in
    fault (``loop_ran_in_fault``), and how long from starting a new emulator on the same bus, through
    ``reset_fault`` (which re-initialises the link), to the arm active again (``recovery_s``). A kill is
    timed only from an active arm: a fault that came before it (a stall of the machine faulting the arm,
    published before the kill) times nothing, is counted in ``faults_before_kill`` with its reason, and that
    kill is done again (at most ``repeats`` such redos). Placement as in :func:`run_loop_bench`: the loop on
    CPU 0, the emulator on CPU 1 at SCHED_FIFO 70."""
    from wamrt.rt.service import make_daemon

    cfg = config or load_config(None)
    loop_cpu, other_cpu = placement()
    cfg = replace(
        cfg,
        loop=replace(cfg.loop, rate_hz=rate_hz, cpu=loop_cpu),
        bus=replace(cfg.bus, interface="udp_multicast"),
    )
    emu = bench_emulator(other_cpu)
    daemon = make_daemon(cfg, bus_port=emu.port)
    out: dict[str, Any] = {
        "rate_hz": rate_hz,
        "hold_cycles": cfg.loop.hold_cycles,
        "hold_ms": 1e3 * cfg.loop.hold_cycles / rate_hz,
        "fault_latency_ms": [],
        "fault_reasons": [],
        "loop_ran_in_fault": [],
        "recovery_s": [],
        "faults_before_kill": [],
    }
    try:
        daemon.start()
        if not wait_until(lambda: daemon.mode == "idle", 20.0) or not activate_arm(daemon, emu):
            raise RuntimeError(f"the daemon did not come up: {daemon.mode} {daemon.fault}")
        redos = 0
        while len(out["fault_latency_ms"]) < repeats:
            time.sleep(1.0)
            daemon.events.get_all(0.0)
            # Stamped before the kill: a stall of this (ordinary) process between the two would otherwise
            # shorten the latency measured (CI saw 36.0 ms, under the 37.2 ms the hold allows at the least).
            t_kill = time.monotonic()
            active = daemon.mode == "active"
            emu.proc.kill()
            emu.proc.wait(5)
            if not wait_until(lambda: daemon.mode == "fault", 5.0):
                raise RuntimeError(f"no fault within 5 s of killing the emulator (mode {daemon.mode})")
            faults = [e for e in daemon.events.get_all(0.1) if e["kind"] == "fault"]
            t_fault = float(faults[0]["t"]) if faults else daemon.fault_at
            reason = faults[0]["detail"].get("reason") if faults else daemon.fault
            before = not active or t_fault < t_kill
            if before:
                out["faults_before_kill"].append(reason if active else f"{daemon.mode}: {daemon.fault}")
            else:
                out["fault_latency_ms"].append(round((t_fault - t_kill) * 1e3, 1))
                out["fault_reasons"].append(reason)
                c0 = daemon.cycles
                time.sleep(0.2)
                out["loop_ran_in_fault"].append(daemon.cycles > c0 + 0.1 * rate_hz)
            emu.close()
            emu = bench_emulator(other_cpu, port=emu.port)
            t0 = time.monotonic()
            daemon.reset_fault()
            up = wait_until(lambda: daemon.mode == "idle", 20.0) and activate_arm(daemon, emu)
            if not before:
                out["recovery_s"].append(round(time.monotonic() - t0, 2) if up else None)
            if not up:
                break
            if before:
                redos += 1
                if redos > repeats:
                    break
    finally:
        daemon.stop()
        emu.close()
    return out
