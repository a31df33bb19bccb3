"""``wamrt fidelity``: the live system against the lock-step run of the same scenario, figure by figure.

1. Live: the emulator and the daemon as processes (as ``make run`` starts them, without the dashboard) on a
   private udp_multicast port and Zenoh endpoint; the arm is activated through the emulator's pendant and
   ``wam/<arm>/state`` and ``wam/<arm>/sim/cycles`` are recorded for ``duration`` s of real time.
2. Lock-step: the same daemon code (``LockstepDaemon``) against the same emulated arm over a virtual bus,
   from the same power-on pose, for the same duration of emulator time.

Both runs become the same table (``fidelity_metrics.FidelityTrace``): each state sample paired with the
ground truth of its own cycle, exactly. The daemon stamps a sample with its cycle's time (``t_cycle``:
CLOCK_MONOTONIC of the loop's wake-up, just before the cycle's GET P) and the emulator stamps its truth at
every GET P it answers with the same clock (``sim/cycles``): the pair is the first truth record at or after
``t_cycle``, within half a period (one GET P per period, so there is only one). Lock-step, both are the
cycle count times the period.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from wamrt.api.payloads import parse_cycles
from wamrt.config import ProcessConfig, Scenario
from wamrt.experiment.fidelity_metrics import RATIO_KEYS, FidelityTrace, Impedance, fidelity_metrics
from wamrt.experiment.progress import Progress
from wamrt.settings import replace
from wamrt.stall_monitor import ATTRIBUTION_KEYS, StallMonitor, irregular_attribution, stall_intervals

HOME = (-2.0, 3.13)
"""The emulated WAM's power-on pose (libbarrett's home), where the daemon activates it in both runs."""

ProgressBar = Callable[[int, str, str], Progress]
"""Makes the display of a run's progress from (total, description, unit): ``Progress`` or one of its
partials; the default ``no_bar`` shows nothing."""


def no_bar(total: int, desc: str, unit: str) -> Progress:
    return Progress.off()


def _imp(m: dict[str, Any]) -> Impedance:
    e = m["impedance"]["effective"]

    def flat(k: str) -> tuple[float, ...]:
        return tuple(float(v) for row in e[k] for v in row)

    return flat("M_d"), flat("B_d"), flat("K_d")


def build_trace(
    states: list[dict[str, Any]], truth_t: np.ndarray, truth: dict[str, np.ndarray], period: float
) -> FidelityTrace:
    """Pair each active state sample with the truth record of its cycle (see the module docstring).

    ``truth_t``: the records' times (s, the clock of ``t_cycle``), increasing; ``truth``: q, qd, x, xd,
    f_contact as (n, 2) arrays. The tool acceleration is the central difference of the true tool velocity
    over the records (every cycle's)."""
    trace = FidelityTrace()
    active = [m for m in states if m.get("mode") == "active" and m.get("t_cycle") is not None]
    if not active:
        trace.counters.update({"cycles": 0.0, "unpaired": 0.0})
        return trace
    first, last = active[0]["loop"], active[-1]["loop"]
    t0 = float(active[0]["t_cycle"])
    trace.events = _mode_changes(states, t0)
    trace.counters.update(
        {
            "cycles": float(len(active)),
            "unpaired": float(len(active)),
            "incomplete_cycles": float(last["incomplete_cycles"] - first["incomplete_cycles"]),
            "late_cycles": float(last["late_cycles"] - first["late_cycles"]),
            "overruns": float(last["overruns"] - first["overruns"]),
        }
    )
    if truth_t.size < 3:
        return trace
    xdd = np.gradient(truth["xd"], truth_t, axis=0)
    unpaired = 0
    for m in active:
        tc = float(m["t_cycle"])
        i = int(np.searchsorted(truth_t, tc - 1e-9))
        if i >= truth_t.size or truth_t[i] - tc > 0.5 * period:
            unpaired += 1
            continue
        irr = m["loop"].get("t_irregular")
        row = {
            "t": tc - t0,
            "since_irregular": tc - float(irr) if irr is not None else math.inf,
        }
        for name, key in (("q", "q"), ("qd", "qd"), ("x", "x"), ("xd", "xd"), ("f", "f_contact")):
            row[f"{name}_1"], row[f"{name}_2"] = truth[key][i]
        row["xdd_1"], row["xdd_2"] = xdd[i]
        for name, key in (
            ("qd_hat", "qd_hat"),
            ("f_hat", "f_hat"),
            ("ref_x", "x_d"),
            ("ref_xd", "xd_d"),
            ("ref_xdd", "xdd_d"),
            ("i_e_hat", "i_e"),
        ):
            v = m[key]
            row[f"{name}_1"] = math.nan if v[0] is None else float(v[0])
            row[f"{name}_2"] = math.nan if v[1] is None else float(v[1])
        trace.add(row, _imp(m))
    trace.counters["unpaired"] = float(unpaired)
    return trace


STALL_WINDOW_S = 0.25
"""A fault counts as following a stall of the daemon when its loop skipped releases this long before it."""


def _mode_changes(states: list[dict[str, Any]], t0: float) -> list[dict[str, Any]]:
    """Every change of mode, fault or phase (t: s since activation): what a run went through. A fault also
    carries ``missed_before``: the releases the daemon's loop skipped in the ``STALL_WINDOW_S`` before it
    (its own stall: the machine did not run it; a real arm's safety board faults on a host silent that
    long too), and ``held_before``: the cycles it held in that window for want of a complete reading (the
    replies late: a stall of the emulator, or frames lost)."""
    out: list[dict[str, Any]] = []
    last: tuple[Any, ...] | None = None
    history: list[tuple[float, float, float]] = []  # (t_cycle, overruns, incomplete cycles so far)
    for m in states:
        tc = m.get("t_cycle")
        loop = m.get("loop") or {}
        if tc is not None and "overruns" in loop:
            history.append((float(tc), float(loop["overruns"]), float(loop.get("incomplete_cycles", 0.0))))
        key = (m.get("mode"), m.get("fault"), m.get("phase"))
        if key != last:
            t = float(tc) - t0 if tc is not None else math.nan
            ev: dict[str, Any] = {"t": round(t, 3), "mode": key[0], "fault": key[1], "phase": key[2]}
            if key[0] == "fault" and history and tc is not None:
                before = [h for h in history if h[0] <= float(tc) - STALL_WINDOW_S]
                base = before[-1] if before else history[0]
                ev["missed_before"] = history[-1][1] - base[1]
                ev["held_before"] = history[-1][2] - base[2]
            out.append(ev)
            last = key
    return out


def followed_a_stall(states: list[dict[str, Any]]) -> bool:
    """The last of ``states`` (state samples in order) is in a fault that the daemon's loop skipped releases
    just before (``missed_before`` of :func:`_mode_changes`): a stall of the daemon, as this module counts
    one."""
    events = _mode_changes(states, 0.0)
    return bool(events) and events[-1]["mode"] == "fault" and events[-1].get("missed_before", 0.0) > 0.0


TIMING_FAULTS = ("no position replies", "no complete position reply", "heartbeat")
"""Faults that are the bus falling silent one way or the other: the pucks' replies missing (all, or some),
or the safety puck hearing no heartbeat from the host."""
HELD_STALL_CYCLES = 5
"""Cycles held for late replies just before a fault that make it follow a stall of the emulator's side (at
500 Hz, 10 ms without a complete reading; one or two held cycles a second are ordinary here)."""


def followed_a_stall_of_the_machine(states: list[dict[str, Any]]) -> bool:
    """The last of ``states`` is in a fault that came with the machine failing to run the stack on time: a
    timing fault itself (:data:`TIMING_FAULTS`), or any fault just after the daemon's loop skipped releases
    or held at least :data:`HELD_STALL_CYCLES` cycles for late replies (``missed_before``,
    ``held_before``). The live tests retry these, as an operator re-activates after one;
    :func:`followed_a_stall` is the daemon's own stall only."""
    events = _mode_changes(states, 0.0)
    if not events or events[-1]["mode"] != "fault":
        return False
    ev = events[-1]
    timing = any(k in str(ev.get("fault") or "") for k in TIMING_FAULTS)
    return timing or ev.get("missed_before", 0.0) > 0.0 or ev.get("held_before", 0.0) >= HELD_STALL_CYCLES


def _truth_arrays(records: list[tuple[float, Any]]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    records.sort(key=lambda r: r[0])
    t = np.array([r[0] for r in records], dtype=float)
    out = {k: np.array([getattr(r[1], k) for r in records], dtype=float) for k in ("q", "qd", "x", "xd")}
    out["f_contact"] = np.array([r[1].f_contact for r in records], dtype=float)
    return t, out


# -- lock-step --------------------------------------------------------------------------------------------


def lockstep_trace(
    cfg: ProcessConfig,
    scenario: Scenario,
    duration_s: float,
    start_offset: float = 0.0,
    sample_phase: int = 0,
    hold_cycles: int = 0,
) -> FidelityTrace:
    """The daemon's cycle lock-step against the emulated arm from its power-on pose (moved by
    ``start_offset`` rad on both joints: members of an ensemble), ``duration_s`` s: the experiments' runner
    (``wamrt.experiment.cycle_run.run_cycle``) with the daemon's own task (the approach first). Sampled as
    the telemetry samples the live run, every ``rate / telemetry rate``-th cycle, ``sample_phase`` cycles
    earlier than the activation's 5th (0) cycle (at 500 Hz and 100 Hz: 0-4). ``hold_cycles``: periods in
    which the arm already carries the idle daemon's holding torque before the daemon activates, as live
    (``activation_hold``)."""
    from wamrt.experiment.cycle_run import TraceRecorder, run_cycle
    from wamrt.experiment.plant import make_plant
    from wamrt.experiment.runner import HOME_Q
    from wamrt.rt.build import build_cycle
    from wamrt.rt.service import daemon_model, load_compensator

    rate = cfg.loop.rate_hz
    n = round(duration_s * rate)
    rec = TraceRecorder(n, ())
    plant = make_plant(scenario, rate, "inprocess")
    try:
        cycle = build_cycle(cfg, daemon_model(cfg), None, load_compensator(cfg.daemon.compensator))
        run_cycle(cycle, plant, (HOME_Q[0] + start_offset, HOME_Q[1] + start_offset), n, rec, hold_cycles)
        counts = {"incomplete_cycles": float(cycle.supervisor.incomplete_cycles)}
    finally:
        plant.close()
    decim = max(1, round(rate / cfg.telemetry.rate_hz))
    return trace_of_run(rec.cols, rec.impedance, rec.events, decim, counts, sample_phase % decim)


def activation_hold(cfg: ProcessConfig, member: int) -> int:
    """Lock-step member ``member``'s periods between the pendant's activate and the daemon's activation.
    Live, the safety puck goes active at the press and the pucks apply the torque the idle daemon sends (its
    gravity hold); the daemon learns of it at its next safety poll, 1 to ``safety_poll_ms`` / period + 1
    periods later, at a phase the press does not set. The members spread over that range (the golden
    ratio's multiples modulo 1: no two alike in the first eight)."""
    polls = cfg.loop.safety_poll_ms * 1e-3 * cfg.loop.rate_hz
    return 1 + round(polls * ((member * 0.6180339887498949) % 1.0))


def trace_of_run(
    cols: dict[str, list[float]],
    impedance: list[Any],
    events: list[dict[str, Any]],
    every: int,
    counters: dict[str, float],
    phase: int = 0,
) -> FidelityTrace:
    """A lock-step run's trace (``wamrt.experiment.cycle_run.TRACE_FIELDS``) as the live run is seen: every
    ``every``-th cycle (the daemon's telemetry samples) from cycle ``every - 1 - phase``, each with the
    ground truth of its own cycle; the tool's true acceleration is the central difference over every
    cycle."""
    trace = FidelityTrace()
    a = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    t = a["t"]
    xd = np.stack([a["xd_1"], a["xd_2"]], axis=1)
    xdd = np.gradient(xd, t, axis=0) if t.size >= 3 else np.zeros_like(xd)
    picked = range(every - 1 - phase, t.size, every)
    for i in picked:
        row = {"t": float(t[i]), "since_irregular": math.inf}
        for name in ("q", "qd", "x", "xd", "f", "qd_hat", "f_hat", "ref_x", "ref_xd", "ref_xdd", "i_e_hat"):
            row[f"{name}_1"], row[f"{name}_2"] = float(a[f"{name}_1"][i]), float(a[f"{name}_2"][i])
        row["xdd_1"], row["xdd_2"] = float(xdd[i, 0]), float(xdd[i, 1])
        imp = impedance[i]
        trace.add(row, (tuple(imp.M_d), tuple(imp.B_d), tuple(imp.K_d)))
    trace.events = list(events)
    trace.counters.update(
        {
            "cycles": float(len(trace)),
            "unpaired": 0.0,
            "late_cycles": 0.0,
            "overruns": 0.0,
            **dict.fromkeys(ATTRIBUTION_KEYS, 0.0),
            **counters,
        }
    )
    return trace


# -- live -------------------------------------------------------------------------------------------------


class _Recorder:
    """``state`` samples and ``sim/cycles`` records from a Zenoh session, kept in memory."""

    def __init__(self, session: Any, arm: str) -> None:
        self.states: list[dict[str, Any]] = []
        self.truth: list[tuple[float, Any]] = []
        self.recording = False
        self._lock = threading.Lock()
        self._subs = [
            session.declare_subscriber(f"wam/{arm}/state", self._on_state),
            session.declare_subscriber(f"wam/{arm}/sim/cycles", self._on_cycles),
        ]

    def _on_state(self, sample: Any) -> None:
        if self.recording:
            m = json.loads(sample.payload.to_bytes())
            with self._lock:
                self.states.append(m)

    def last_seq(self) -> int:
        """The highest ``seq`` of the state samples received so far (-1: none)."""
        with self._lock:
            return max((int(m["seq"]) for m in self.states), default=-1)

    def _on_cycles(self, sample: Any) -> None:
        if not self.recording:
            return
        rows = [
            (r[0], _TruthRow((r[2], r[3]), (r[4], r[5]), (r[6], r[7]), (r[8], r[9]), (r[10], r[11])))
            for r in parse_cycles(sample.payload.to_bytes())
        ]
        with self._lock:
            self.truth.extend(rows)

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()


@dataclasses.dataclass(frozen=True)
class _TruthRow:
    q: tuple[float, float]
    qd: tuple[float, float]
    x: tuple[float, float]
    xd: tuple[float, float]
    f_contact: tuple[float, float]


def live_trace(
    cfg: ProcessConfig,
    duration_s: float,
    progress: Callable[[str], None] = lambda s: None,
    bar: ProgressBar = no_bar,
) -> FidelityTrace:
    """The live stack for ``duration_s`` s of real time after activation (see the module docstring);
    ``bar``: the recording's progress (s)."""
    from dashboard.demo import DemoStack, free_port

    with tempfile.TemporaryDirectory(prefix="wamrt-fidelity-") as tmp:
        cfg = replace(cfg, auth=replace(cfg.auth, token_file=str(Path(tmp) / "token")))
        stack = DemoStack(
            cfg,
            bus="udp_multicast",
            port=free_port(),
            zenoh_port=free_port(),
            workdir=Path(tmp),
            dashboard=False,
        )
        stack.start()
        rec: _Recorder | None = None
        try:
            rec = _Recorder(stack.session, stack.cfg_client.zenoh.arm)
            # Recording from before the activation: the pendant's activate is seen only when the status is
            # next polled (up to 0.2 s later), and the first cycles after it (the arm taking its own weight)
            # are part of the run, as they are of the lock-step run.
            rec.recording = True
            progress("live: waiting for the daemon, then the pendant's activate")
            mode = stack.activate(90.0)
            if mode != "active":
                raise RuntimeError(f"the arm did not become active: {mode}\n{stack.log_tail('daemon')}")
            seen_at_activation = rec.last_seq()
            monitor = StallMonitor(duration_s + 1.0, 1.0 / cfg.loop.rate_hz)
            progress(f"live: recording {duration_s:.0f} s")
            t_end = time.monotonic() + duration_s
            shown = bar(math.ceil(duration_s), "live run", "s")
            while time.monotonic() < t_end:
                dead = stack.dead()
                if dead is not None:
                    shown.close()
                    raise RuntimeError(f"the {dead} exited:\n{stack.log_tail(dead)}")
                time.sleep(0.2)
                shown.update(math.ceil(duration_s - max(0.0, t_end - time.monotonic())))
            shown.close()
            time.sleep(0.2)  # the last cycles' truth batch
            rec.recording = False
            stalls = stall_intervals(monitor.finish(timeout=10.0))
        finally:
            if rec is not None:
                rec.close()
            stack.stop()
            stack.cleanup()
        states = activation_window(sorted(rec.states, key=lambda m: m["seq"]), seen_at_activation, duration_s)
        t, arrays = _truth_arrays(list(rec.truth))
        trace = build_trace(states, t, arrays, 1.0 / cfg.loop.rate_hz)
        if states:
            mark_machine_stalls(trace.events, float(states[0]["t_cycle"]), stalls)
            trace.counters.update(irregular_attribution(states, stalls))
        return trace


def activation_window(
    states: list[dict[str, Any]], seen_at_activation: int, duration_s: float
) -> list[dict[str, Any]]:
    """The state samples (in ``seq`` order) of the run: from the activation the pendant's press led to
    (the first active sample after the last inactive one with ``seq <= seen_at_activation``, the highest
    seq received when the status first read active; an activation that faulted and was retried before that
    is left out) for ``duration_s`` s of ``t_cycle`` (the lock-step run's length). Samples without a
    ``t_cycle`` (no cycle yet) never start the run."""
    start = 0
    for i, m in enumerate(states):
        if int(m["seq"]) > seen_at_activation:
            break
        if m.get("mode") != "active" or m.get("t_cycle") is None:
            start = i + 1
    run = states[start:]
    if not run or run[0].get("t_cycle") is None:
        return []
    t0 = float(run[0]["t_cycle"])
    return [m for m in run if m.get("t_cycle") is None or float(m["t_cycle"]) - t0 < duration_s - 1e-9]


def mark_machine_stalls(events: list[dict[str, Any]], t0: float, stalls: list[tuple[float, float]]) -> None:
    """Give each fault in ``events`` (t: s since ``t0``, CLOCK_MONOTONIC s) ``stall_before_ms``: the longest
    stall of the machine (:mod:`wamrt.stall_monitor`, [start, end] s) that overlapped the
    ``STALL_WINDOW_S`` before it, 0 when none did."""
    for ev in events:
        if ev.get("mode") != "fault":
            continue
        t = t0 + float(ev["t"])
        near = [b - a for a, b in stalls if b >= t - STALL_WINDOW_S and a <= t]
        ev["stall_before_ms"] = round(1e3 * max(near, default=0.0), 1)


# -- both -------------------------------------------------------------------------------------------------


def save_trace(path: Path, trace: FidelityTrace) -> None:
    """A run's paired cycles (``.npz``: one array per column, the effective impedance as (n, 3, 4)) and its
    events (a ``.json`` beside it)."""
    data = {k: np.asarray(v) for k, v in trace.cols.items()}
    data["impedance"] = np.asarray(trace.impedance, dtype=float)
    np.savez_compressed(path, **data)  # type: ignore[arg-type]
    path.with_suffix(".events.json").write_text(json.dumps(trace.events, indent=1) + "\n")


def run_fidelity(
    cfg: ProcessConfig,
    scenario: Scenario,
    duration_s: float = 40.0,
    progress: Callable[[str], None] = lambda s: None,
    out_dir: Path | None = None,
    ensemble: int = 1,
    bar: ProgressBar = no_bar,
    repeat: int = 1,
) -> dict[str, Any]:
    """Both runs and their figures: {"live": {...}, "lockstep": {...}, "ratio": {...}}; with ``out_dir``,
    also each run's paired cycles and events there (live.npz, lockstep.npz, *.events.json), the
    figure of both runs (fidelity.png, ``fidelity_plots``; its path in "plot") and the result itself with
    its provenance (``fidelity.json``, what ``wamrt.experiment.fidelity_table`` renders). ``bar``: the
    progress of the live recording and of the lock-step members.

    ``ensemble`` > 1: the lock-step run is repeated from start poses k x 1e-9 rad apart (k = 0 .. n-1): the
    contact runs are chaotic (a joint reversing in stiction sticks or slips on a difference that small), so
    one run's contact figures are one sample. Member k is also sampled k cycles earlier (modulo the
    telemetry's decimation), as the live telemetry's phase is arbitrary. The lock-step figures are then the
    members' medians, and
    ``lockstep_range`` holds each figure's [min, max]: the live run's figures are as comparable to that
    spread as to the median.

    ``repeat`` > 1: that many live runs, one after another, against the one lock-step ensemble: "live" then
    holds the live runs' medians, ``live_range`` their [min, max], ``live_faults`` every run's faults, and
    ``live_outside`` per figure the live runs outside the lock-step range widened by ``WIDEN`` (a comparison
    of distributions, where one live run is one more sample of a chaotic contact)."""
    from wamrt.experiment.fidelity_plots import plot_fidelity
    from wamrt.experiment.provenance import provenance
    from wamrt.rt.service import nominal_model

    started = provenance()  # the code that ran, before a long run gives the tree time to change
    cfg = replace(cfg, emulator=scenario.emulator)
    model = nominal_model("true")  # figures use the true kinematics (the reference's joint rates)
    live_runs: list[dict[str, Any]] = []
    live_tr = FidelityTrace()
    for run in range(repeat):
        if repeat > 1:
            progress(f"live run {run + 1} of {repeat}")
        tr_live = live_trace(cfg, duration_s, progress, bar)
        live_tr = tr_live if run == 0 else live_tr
        live_runs.append(fidelity_metrics(tr_live, model))
    progress("lock-step: the same daemon, the same scenario")
    members = []
    plot: Path | None = None
    shown = bar(ensemble, "lock-step", "runs")
    for member in range(ensemble):
        # The live telemetry samples the cycles at a phase the activation does not set: the members
        # spread over the phases (a fast transient, such as the arm taking its weight at activation, is
        # seen at its peak by some samplings and not by others).
        tr = lockstep_trace(
            cfg,
            scenario,
            duration_s,
            start_offset=member * 1e-9,
            sample_phase=member,
            hold_cycles=activation_hold(cfg, member),
        )
        if member == 0 and out_dir is not None:
            out_dir.mkdir(parents=True, exist_ok=True)
            save_trace(out_dir / "live.npz", live_tr)
            save_trace(out_dir / "lockstep.npz", tr)
            plot = plot_fidelity(out_dir / "fidelity.png", live_tr, tr)
        members.append(fidelity_metrics(tr, model))
        shown.update(member + 1)
    shown.close()
    live, live_spread = _median_of(live_runs)
    lock, spread = _median_of(members)
    ratio: dict[str, Any] = {}
    for k in RATIO_KEYS:
        a, b = live.get(k), lock.get(k)
        if isinstance(a, list) and isinstance(b, list):
            ratio[k] = [x / y if y else math.nan for x, y in zip(a, b, strict=True)]
        elif isinstance(a, float) and isinstance(b, float):
            ratio[k] = a / b if b else math.nan
    res: dict[str, Any] = {
        "duration_s": duration_s,
        "rate_hz": cfg.loop.rate_hz,
        "scenario": scenario.name,
        "lockstep_members": ensemble,
        "live": live,
        "lockstep": lock,
        "lockstep_range": spread,
        "ratio": ratio,
    }
    if repeat > 1:
        res["live_runs"] = repeat
        res["live_range"] = live_spread
        res["live_faults"] = [m.get("faults", []) for m in live_runs]
        res["live_faults_unexplained"] = [m.get("faults_unexplained", []) for m in live_runs]
        res["live_outside"] = _outside(live_runs, spread)
    if plot is not None:
        res["plot"] = str(plot)
    res["provenance"] = started
    if out_dir is not None:
        stored = {**res, "plot": plot.name} if plot is not None else res  # beside it, wherever it is moved
        (out_dir / "fidelity.json").write_text(json.dumps(stored, indent=1, allow_nan=True) + "\n")
    return res


WIDEN = 1.25
"""A live run counts as inside the lock-step spread when within [min / WIDEN, max x WIDEN]."""


def _outside(runs: list[dict[str, Any]], spread: dict[str, Any]) -> dict[str, int]:
    """Per ratio figure: how many of ``runs`` fall outside the lock-step range widened by ``WIDEN`` (on any
    element); figures without a range (one lock-step member) are left out."""
    out: dict[str, int] = {}
    for k in RATIO_KEYS:
        rng = spread.get(k)
        if rng is None:
            continue
        pairs = rng if isinstance(rng[0], list) else [rng]
        n = 0
        for m in runs:
            v = m.get(k)
            vals = v if isinstance(v, list) else [v]
            if any(
                isinstance(x, float | int) and not (lo / WIDEN <= x <= hi * WIDEN)
                for x, (lo, hi) in zip(vals, pairs, strict=False)
            ):
                n += 1
        out[k] = n
    return out


def _median_of(members: list[dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    """Per figure: the members' median (one member: itself) and [min, max] (lists per element)."""
    if len(members) == 1:
        return members[0], {}
    med: dict[str, Any] = {}
    rng: dict[str, Any] = {}
    for k, v in members[0].items():
        vals = [m[k] for m in members]
        if isinstance(v, list) and v and all(isinstance(x, float | int) for x in v):
            arr = np.array(vals, dtype=float)
            med[k] = [float(x) for x in np.median(arr, axis=0)]
            rng[k] = [[float(a), float(b)] for a, b in zip(arr.min(axis=0), arr.max(axis=0), strict=True)]
        elif isinstance(v, float | int) and not isinstance(v, bool):
            arr = np.array(vals, dtype=float)
            med[k] = float(np.median(arr))
            rng[k] = [float(arr.min()), float(arr.max())]
        else:
            med[k] = v
    return med, rng


ROWS = (
    ("force_error_contact_rms", "force estimate error in contact, RMS (N)"),
    ("impedance_error_truth_contact_rms", "I_e from ground truth in contact, RMS (N)"),
    ("impedance_error_est_contact_rms", "I_e from the estimates in contact, RMS (N)"),
    ("velocity_error_rms", "velocity estimate error, RMS (rad/s)"),
    ("free_force_rms", "estimated force in free space, RMS (N)"),
    ("free_force_max", "estimated force in free space, max (N)"),
    ("free_speed_excess_max", "free space: joint speed over the reference's, max (rad/s)"),
    ("contact_force_peak", "peak contact force (N)"),
    ("contact_s", "time in contact (s)"),
    ("paper_start_s", "the approach's end (s since activation)"),
    ("force_error_after_irregular_rms", "force error, 50 ms after an incomplete or late cycle (N)"),
    ("force_error_regular_rms", "force error, the other contact cycles (N)"),
    ("velocity_error_regular_rms", "velocity estimate error, the other cycles (rad/s)"),
    ("free_force_regular_rms", "free-space force, the other free cycles, RMS (N)"),
    ("samples_after_irregular", "contact samples after an incomplete or late cycle"),
    ("cycles", "state samples while active"),
    ("unpaired", "samples without their cycle's truth"),
    ("incomplete_cycles", "incomplete cycles (position replies missing)"),
    ("late_cycles", "late cycles"),
    ("irregular_in_stalls", "of those incomplete or late: in a stall of the machine"),
    ("irregular_other", "of those incomplete or late: no stall of the machine near"),
    ("incomplete_other", "of the incomplete ones: no stall of the machine near"),
    ("overruns", "missed releases"),
    ("faults", "faults (s since activation: reason)"),
    ("faults_unexplained", "faults without a stall of the daemon just before"),
)


def format_report(res: dict[str, Any]) -> str:
    """The side-by-side table ``wamrt fidelity`` prints."""

    def fmt(v: Any) -> str:
        if isinstance(v, list):
            return " / ".join(fmt(x) for x in v)
        if isinstance(v, float):
            if math.isnan(v):
                return "-"
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:.0f}"
        return str(v)

    n = res.get("lockstep_members", 1)
    reps = res.get("live_runs", 1)
    lines = [
        f"wamrt fidelity: {res['duration_s']:.0f} s at {res['rate_hz']:.0f} Hz, "
        f"scenario {res['scenario']!r}; pairs are x / z or q1 / q2"
        + (
            f"; lock-step: median of {n} runs from start poses 1e-9 rad apart (sampled at telemetry phases "
            "0, 1, ...), range below"
            if n > 1
            else ""
        )
        + (f"; live: median of {reps} runs, range below" if reps > 1 else ""),
        f"{'figure':58s} {'live':>17s} {'lock-step':>17s} {'live/lock-step':>15s}",
    ]
    for key, label in ROWS:
        live, lock = res["live"].get(key), res["lockstep"].get(key)
        ratio = res["ratio"].get(key)
        lines.append(
            f"{label:58s} {fmt(live):>17s} {fmt(lock):>17s} {fmt(ratio) if ratio is not None else '':>15s}"
        )
        spread = res.get("lockstep_range", {}).get(key)
        live_spread = res.get("live_range", {}).get(key)
        if key in RATIO_KEYS and (spread is not None or live_spread is not None):
            a = "(" + fmt(live_spread) + ")" if live_spread is not None else ""
            b = "(" + fmt(spread) + ")" if spread is not None else ""
            outside = res.get("live_outside", {}).get(key)
            note = f"{outside} of {reps} outside" if outside is not None else ""
            lines.append(f"{'':58s} {a:>17s} {b:>17s} {note:>15s}")
    for i, faults in enumerate(res.get("live_faults", [])):
        if faults:
            lines.append(f"live run {i + 1}: faults {faults}")
    if res.get("plot"):
        lines.append(f"plot: {res['plot']}")
    return "\n".join(lines)
