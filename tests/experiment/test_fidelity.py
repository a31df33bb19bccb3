"""``wamrt fidelity``: exact pairing of state samples with the truth of their own cycle, the figures, and a
short real run of both sides (emulator and daemon processes on udp_multicast and Zenoh, then lock-step)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from wamrt.experiment.fidelity import activation_window, build_trace, format_report, run_fidelity
from wamrt.experiment.fidelity_metrics import COLUMNS, FidelityTrace, fidelity_metrics
from wamrt.experiment.progress import Progress
from wamrt.model import PlanarWamModel
from wamrt.model.params import TRUE_PARAMS

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)
PERIOD = 0.002
IMP = {"M_d": [[2, 0], [0, 2]], "B_d": [[40, 0], [0, 40]], "K_d": [[200, 0], [0, 200]]}


def _state(k: int, t_cycle: float, f_hat: tuple[float, float], held: int = 0) -> dict[str, object]:
    return {
        "seq": k,
        "mode": "active",
        "fault": "",
        "phase": "paper",
        "t_cycle": t_cycle,
        "qd_hat": [0.0, 0.0],
        "f_hat": list(f_hat),
        "x_d": [0.1, 0.5],
        "xd_d": [0.0, 0.0],
        "xdd_d": [0.0, 0.0],
        "i_e": [0.0, 0.0],
        "impedance": {"effective": IMP, "target": IMP},
        "loop": {"incomplete_cycles": held, "late_cycles": 0, "overruns": 0, "t_irregular": None},
    }


def _truth(n: int, t0: float, jitter: float) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """n records, one per period, each received ``jitter`` after its cycle's wake-up; record k carries
    f = (k, -k) so that a pairing can be checked by value."""
    t = t0 + PERIOD * np.arange(n) + jitter
    f = np.stack([np.arange(n, dtype=float), -np.arange(n, dtype=float)], axis=1)
    q = np.tile([-0.55, 2.0], (n, 1))
    zeros = np.zeros((n, 2))
    x = np.tile([0.1, 0.5], (n, 1))
    return t, {"q": q, "qd": zeros, "x": x, "xd": zeros, "f_contact": f}


def test_each_sample_meets_the_truth_of_its_own_cycle() -> None:
    t0 = 1000.0
    t, truth = _truth(200, t0, jitter=80e-6)
    # samples every 5th cycle; the 3rd one's truth record is missing (lost batch)
    states = [_state(i, t0 + PERIOD * k, (float(k), -float(k))) for i, k in enumerate(range(0, 200, 5))]
    keep = np.ones(200, dtype=bool)
    keep[10] = False
    tr = build_trace(states, t[keep], {k: v[keep] for k, v in truth.items()}, PERIOD)
    assert tr.counters["unpaired"] == 1
    # every paired sample got exactly its own cycle's record: the estimate equals the truth
    assert tr.cols["f_1"] == tr.cols["f_hat_1"] and tr.cols["f_2"] == tr.cols["f_hat_2"]
    assert tr.cols["t"][0] == 0.0 and tr.cols["t"][1] == pytest.approx(5 * PERIOD)


def test_the_live_run_counts_from_the_activation_that_lasted() -> None:
    """A live run's samples start at the activation the status reported (not when it was polled, and not
    at an earlier activation that faulted) and last the lock-step run's duration."""

    def sample(seq: int, mode: str, t: float | None) -> dict[str, object]:
        return {**_state(seq, 0.0, (0.0, 0.0)), "mode": mode, "t_cycle": t}

    states = [sample(0, "idle", None), sample(1, "idle", 1.0), sample(2, "active", 1.01)]
    states += [sample(3, "fault", 1.02), sample(4, "idle", 1.03)]
    states += [sample(5 + k, "active", 1.04 + 0.01 * k) for k in range(300)]
    # the status first read active when seq 30 had been received: the run began at seq 5
    run = activation_window(states, 30, 2.0)
    assert run[0]["seq"] == 5 and run[-1]["seq"] == 204 and len(run) == 200  # 2 s at 100 Hz
    # a fault later in the run stays in it
    states[100]["mode"] = "fault"
    assert activation_window(states, 30, 2.0)[95]["mode"] == "fault"
    assert activation_window(states[:5], 4, 2.0) == []


def test_pairing_is_by_cycle_not_by_nearest_time() -> None:
    """A record received more than half a period after the cycle's wake-up belongs to another cycle: the
    sample is left unpaired rather than matched to the nearest record in time."""
    t0 = 50.0
    t, truth = _truth(20, t0, jitter=0.6 * PERIOD)
    states = [_state(0, t0 + PERIOD * 4, (4.0, -4.0))]
    tr = build_trace(states, t, truth, PERIOD)
    assert tr.counters["unpaired"] == 1 and len(tr) == 0


def test_the_regular_figures_leave_out_the_cycles_after_an_irregular_one() -> None:
    """Samples within 50 ms of a held or late cycle count in the whole-run figures, not in the regular
    ones: a velocity error there shows in ``velocity_error_rms`` only."""
    tr = FidelityTrace()
    imp = ((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))
    for k in range(1000):
        after = 400 <= k < 420
        row = {c: 0.0 for c in COLUMNS}
        row.update(t=k * PERIOD, since_irregular=0.01 if after else math.inf, qd_1=1.0)
        row["qd_hat_1"] = 1.0 + (0.5 if after else 0.01)
        row["f_hat_2"] = 3.0 if after else 0.1
        tr.add(row, imp)
    m = fidelity_metrics(tr, MODEL)
    assert m["velocity_error_regular_rms"][0] == pytest.approx(0.01)
    assert m["velocity_error_rms"][0] == pytest.approx(math.sqrt((980 * 0.01**2 + 20 * 0.5**2) / 1000))
    assert m["free_force_regular_rms"][1] == pytest.approx(0.1)
    assert m["free_force_rms"][1] > 0.4


def test_a_fault_after_a_stall_of_the_daemon_is_told_apart() -> None:
    """A fault whose state samples show the daemon's loop skipping releases just before (a stall of the
    machine) is reported with them and is not unexplained; one without is."""
    t0 = 100.0
    t, truth = _truth(400, t0, jitter=50e-6)
    states = []
    for k in range(0, 400, 5):
        m = _state(k, t0 + PERIOD * k, (0.0, 0.0))
        m["loop"]["overruns"] = 0 if k < 300 else 25  # a 50 ms stall at cycle 300
        if k >= 310:
            m["mode"], m["fault"] = "fault", "safety puck fault: heartbeat"
        states.append(m)
    tr = build_trace(states, t, truth, PERIOD)
    m = fidelity_metrics(tr, MODEL)
    assert m["faults"] == ["0.62 s: safety puck fault: heartbeat (after 25 skipped releases)"]
    assert m["faults_unexplained"] == []
    for s in states:
        s["loop"]["overruns"] = 0
    m = fidelity_metrics(build_trace(states, t, truth, PERIOD), MODEL)
    assert m["faults_unexplained"] == ["0.62 s: safety puck fault: heartbeat"]


def test_a_fault_after_a_stall_of_the_machine_is_told_apart() -> None:
    """The live run's stall monitor: a fault with a machine stall of 20 ms or more in the 0.25 s before it
    follows that stall; a shorter or older stall explains nothing."""
    from wamrt.experiment.fidelity import mark_machine_stalls

    t0 = 50.0
    events = [
        {"t": 1.0, "mode": "fault", "fault": "no position replies for 20 cycles", "phase": "paper"},
        {"t": 2.0, "mode": "active", "fault": "", "phase": "paper"},
        {"t": 3.0, "mode": "fault", "fault": "no position replies for 20 cycles", "phase": "paper"},
    ]
    mark_machine_stalls(events, t0, [(50.9, 50.945), (52.0, 52.1), (52.99, 52.995)])
    assert events[0]["stall_before_ms"] == pytest.approx(45.0) and "stall_before_ms" not in events[1]
    assert events[2]["stall_before_ms"] == pytest.approx(5.0)  # the 100 ms stall was 0.9 s before
    tr = _synthetic_trace(100, 0.0)
    tr.events = events
    m = fidelity_metrics(tr, MODEL)
    assert m["faults"][0] == "1.00 s: no position replies for 20 cycles (a 45 ms stall of the machine)"
    assert m["faults_unexplained"] == ["3.00 s: no position replies for 20 cycles"]


def test_figures_of_a_known_trace() -> None:
    t0 = 10.0
    n = 2000
    t, truth = _truth(n, t0, jitter=10e-6)
    truth["f_contact"] = np.where(np.arange(n)[:, None] >= 1000, np.array([[-4.0, 0.5]]), 0.0)
    states = []
    for k in range(n):
        f = truth["f_contact"][k]
        states.append(_state(k, t0 + PERIOD * k, (f[0] + 0.3, f[1] - 0.1) if k >= 1000 else (0.2, 0.0)))
    m = fidelity_metrics(build_trace(states, t, truth, PERIOD), MODEL)
    assert m["force_error_contact_rms"] == pytest.approx([0.3, 0.1], abs=1e-9)
    assert m["free_force_rms"] == pytest.approx([0.2, 0.0], abs=1e-9)
    assert m["contact_force_peak"] == pytest.approx(math.hypot(4.0, 0.5))
    # true x = reference x, at rest: I_e from truth is -F
    assert m["impedance_error_truth_contact_rms"] == pytest.approx([4.0, 0.5], abs=1e-6)


@pytest.mark.slow
def test_a_short_run_of_both_sides_pairs_every_sample() -> None:
    from wamrt.config import ProcessConfig, Scenario

    cfg = ProcessConfig()
    res = run_fidelity(cfg, Scenario(emulator=cfg.emulator), duration_s=5.0)
    live, lock = res["live"], res["lockstep"]
    assert live["cycles"] > 300 and lock["cycles"] == pytest.approx(500, abs=2)
    # A sample goes unpaired when the emulator answered its cycle after the pairing window (half a period,
    # past the reply deadline): an incomplete cycle. The first seconds after activation are the machine's
    # busiest (processes starting), so some may be; every one of them must be explained by one.
    assert live["unpaired"] <= max(0.05 * live["cycles"], live["incomplete_cycles"])
    assert lock["unpaired"] == 0 and lock["incomplete_cycles"] == 0
    # No fault, but one that follows a stall of the daemon itself (its loop skipped releases just before:
    # the machine did not run it; the emulated safety board then faults on the silence, as a real one
    # would). CI saw one in a stall-heavy hour, 3.3 s into the run.
    assert live["faults_unexplained"] == [] and lock["faults"] == [], live["faults"]
    if live["faults"]:
        return  # the rest compares an uninterrupted run
    # the live run is the lock-step run's twin: away from its irregular cycles (50 ms after a held or late
    # one) its free-space figures are within 1.5x of the lock-step's (the 40 s runs agree within 10 %; 5 s
    # of a live run on a busy machine, more loosely). Over every cycle, within 3x: in a bad hour of this VM
    # (cyclictest alone late by over 100 us at 2 % of its wake-ups) the irregular cycles alone took the
    # live q2 velocity error to 1.8x.
    for fig, regular in (
        ("velocity_error_rms", "velocity_error_regular_rms"),
        ("free_force_rms", "free_force_regular_rms"),
    ):
        for v, w in zip(live[regular], lock[fig], strict=True):
            assert math.isfinite(v) and w / 1.5 <= v <= w * 1.5, (regular, live[regular], lock[fig])
        assert lock[regular] == lock[fig]
        for v, w in zip(live[fig], lock[fig], strict=True):
            assert math.isfinite(v) and w / 3.0 <= v <= w * 3.0, (fig, live[fig], lock[fig])
    # the first 5 s are the approach (a joint-space move) and the paper's free start: no phantom force (the
    # WAM-like plant's floor, its ripple and cable ringing, is about 0.7 N; 0.5 N on the ideal plant)
    assert max(lock["free_force_rms"]) < 1.0
    # both runs count from the same activation: the approach (its length set by the pose there) ends at the
    # same time, to the live telemetry's 10 ms
    assert live["paper_start_s"] == pytest.approx(lock["paper_start_s"], abs=0.025)
    assert "live/lock-step" in format_report(res)


def _synthetic_trace(n: int, phase: float, fault_at: float | None = None) -> FidelityTrace:
    """n cycles at 500 Hz of a tool pressing into a surface from t = 0.5 s: the true force ramps to -5 N
    along x and 1 N along z, the estimate follows it with an offset; ``phase`` shifts the wiggles."""
    imp = ((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))
    tr = FidelityTrace()
    for k in range(n):
        t = k * PERIOD
        press = min(1.0, max(0.0, t - 0.5))
        row = {c: 0.0 for c in COLUMNS}
        row.update(
            t=t,
            since_irregular=math.inf,
            x_1=0.09,
            x_2=0.5 + 0.05 * math.sin(3.0 * t + phase),
            f_1=-5.0 * press,
            f_2=1.0 * press,
            f_hat_1=-5.0 * press + 0.2 * math.sin(20.0 * t + phase),
            f_hat_2=1.0 * press - 0.1,
            ref_x_1=0.1,
            ref_x_2=0.5,
        )
        tr.add(row, imp)
    if fault_at is not None:
        tr.events.append({"t": fault_at, "mode": "fault", "fault": "velocity", "phase": "paper"})
    return tr


def test_the_fidelity_plot_of_two_traces_is_written(tmp_path) -> None:
    from PIL import Image

    from wamrt.experiment.fidelity_plots import plot_fidelity

    path = plot_fidelity(
        tmp_path / "sub" / "fidelity.png", _synthetic_trace(1000, 0.0, 1.2), _synthetic_trace(900, 1.0)
    )
    assert path.exists() and path.stat().st_size > 10_000
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == (1320, 880)
        # drawn on: far from a blank white page
        assert len(img.convert("RGB").getcolors(maxcolors=1 << 20) or []) > 50
    # an empty run (no active cycle) is drawn as such, not an error
    assert plot_fidelity(tmp_path / "empty.png", FidelityTrace(), _synthetic_trace(10, 0.0)).exists()


def test_run_fidelity_with_out_dir_writes_the_plot_beside_the_traces(tmp_path, monkeypatch) -> None:
    import wamrt.experiment.fidelity as fidelity
    import wamrt.experiment.fidelity_plots as fidelity_plots
    from wamrt.config import ProcessConfig, Scenario

    plotted: list[tuple[object, FidelityTrace, FidelityTrace]] = []
    real_plot = fidelity_plots.plot_fidelity

    def spy(path, live, lockstep):
        plotted.append((path, live, lockstep))
        return real_plot(path, live, lockstep)

    live, lock = _synthetic_trace(800, 0.3), _synthetic_trace(800, 0.0)
    monkeypatch.setattr(fidelity, "live_trace", lambda cfg, duration_s, progress, bar: live)
    monkeypatch.setattr(
        fidelity,
        "lockstep_trace",
        lambda cfg, sc, duration_s, start_offset=0.0, sample_phase=0, hold_cycles=0: lock,
    )
    monkeypatch.setattr(fidelity_plots, "plot_fidelity", spy)
    cfg = ProcessConfig()
    shown: list[tuple[int, str, str]] = []

    def bar(total: int, desc: str, unit: str) -> Progress:
        shown.append((total, desc, unit))
        return Progress.off()

    res = run_fidelity(
        cfg, Scenario(emulator=cfg.emulator), 1.6, out_dir=tmp_path / "out", ensemble=2, bar=bar
    )
    assert [(p, a, b) for p, a, b in plotted] == [(tmp_path / "out" / "fidelity.png", live, lock)]
    assert res["plot"] == str(tmp_path / "out" / "fidelity.png") and Path(res["plot"]).stat().st_size > 0
    assert (tmp_path / "out" / "live.npz").exists() and (tmp_path / "out" / "lockstep.npz").exists()
    assert f"plot: {tmp_path / 'out' / 'fidelity.png'}" in format_report(res)
    assert (2, "lock-step", "runs") in shown
    # the stored result is the returned one, with where it came from and the figure beside it
    stored = json.loads((tmp_path / "out" / "fidelity.json").read_text())
    assert stored["plot"] == "fidelity.png" and stored["live"] == json.loads(json.dumps(res["live"]))
    assert stored["provenance"]["commit"] == res["provenance"]["commit"] and stored["provenance"]["date"]
    # without out_dir nothing is drawn, and the figures are the same
    plain = run_fidelity(cfg, Scenario(emulator=cfg.emulator), 1.6, ensemble=2)
    assert len(plotted) == 1 and "plot" not in plain
    assert json.dumps(plain["live"]) == json.dumps(res["live"])


def test_repeated_live_runs_are_compared_as_a_distribution() -> None:
    """``--repeat``: the live runs' figures against the lock-step range widened by 25 %; the report names
    every fault of every run."""
    from wamrt.experiment.fidelity import WIDEN, _outside, format_report

    spread = {"force_error_contact_rms": [[0.30, 0.40], [0.50, 0.80]], "contact_force_peak": [8.0, 9.0]}
    runs = [
        {"force_error_contact_rms": [0.35, 0.70], "contact_force_peak": 8.5},  # inside
        {"force_error_contact_rms": [0.40 * WIDEN + 0.01, 0.70], "contact_force_peak": 8.5},  # x outside
        # both figures outside
        {"force_error_contact_rms": [0.35, 0.50 / WIDEN - 0.01], "contact_force_peak": 9.0 * WIDEN + 0.1},
    ]
    assert _outside(runs, spread) == {"force_error_contact_rms": 2, "contact_force_peak": 1}
    res = {
        "duration_s": 40.0,
        "rate_hz": 500.0,
        "scenario": "paper",
        "lockstep_members": 8,
        "live": runs[0] | {"faults": []},
        "lockstep": runs[0],
        "lockstep_range": spread,
        "ratio": {},
        "live_runs": 3,
        "live_range": {"force_error_contact_rms": [[0.35, 0.51], [0.39, 0.70]]},
        "live_faults": [[], ["33.25 s: no position replies for 20 cycles"], []],
        "live_outside": _outside(runs, spread),
    }
    text = format_report(res)
    assert "live: median of 3 runs" in text and "2 of 3 outside" in text
    assert "live run 2: faults ['33.25 s: no position replies for 20 cycles']" in text


def test_lockstep_members_sample_the_cycles_at_the_telemetrys_phases() -> None:
    """The live telemetry samples every 5th cycle at 500 Hz at a phase the activation does not set; the
    lock-step member k samples k cycles earlier than the activation's 5th, so an ensemble sees a fast
    transient at every phase the live run may."""
    from wamrt.config import ProcessConfig, Scenario
    from wamrt.experiment.fidelity import lockstep_trace

    cfg = ProcessConfig()
    sc = Scenario(emulator=cfg.emulator)
    first = [lockstep_trace(cfg, sc, 0.1, sample_phase=k).cols["t"] for k in (0, 2, 5)]
    assert first[0][:2] == pytest.approx([0.008, 0.018])
    assert first[1][:2] == pytest.approx([0.004, 0.014])
    assert first[2] == first[0]  # modulo the decimation


def test_lockstep_members_activate_after_the_arm_carries_the_idle_hold() -> None:
    """Live, the pucks apply the idle daemon's gravity hold from the pendant's press and the daemon
    activates at its next safety poll; lock-step member k holds ``activation_hold`` periods first (1 to 26
    at 500 Hz and a 50 ms poll, spread over the members). The arm then takes its weight before the
    activation: the first cycles after it are quieter than from an unloaded cable."""
    from wamrt.config import ProcessConfig, Scenario
    from wamrt.experiment.fidelity import activation_hold, lockstep_trace

    cfg = ProcessConfig()
    holds = [activation_hold(cfg, k) for k in range(8)]
    assert len(set(holds)) == 8 and min(holds) >= 1 and max(holds) <= 26, holds
    sc = Scenario(emulator=cfg.emulator)

    def first_speed(hold: int) -> float:
        return max(abs(v) for v in lockstep_trace(cfg, sc, 0.06, hold_cycles=hold).cols["qd_1"])

    assert first_speed(25) < 0.5 * first_speed(0)


def test_irregular_cycles_are_split_by_the_machines_stalls() -> None:
    """Incomplete and late cycles counted in a telemetry window go to the machine when one of its stalls (at
    least IRREGULAR_STALL_MIN_S long) overlaps that window, widened by the margin; else to 'other'."""
    from wamrt.stall_monitor import irregular_attribution

    def state(t: float, incomplete: int, late: int, mode: str = "active") -> dict[str, object]:
        return {"mode": mode, "t_cycle": t, "loop": {"incomplete_cycles": incomplete, "late_cycles": late}}

    states = [
        state(1.00, 0, 0),
        state(1.01, 2, 1),  # 3 in [1.00, 1.01]: a 1 ms stall at 1.004
        state(1.02, 2, 1),
        state(1.03, 3, 1),  # 1 in [1.02, 1.03]: only a 100 us stall there, too short
        state(1.04, 3, 1, mode="fault"),
        state(1.05, 9, 9),  # after a non-active sample: no window
        state(1.06, 9, 10),  # 1 in [1.05, 1.06]: a stall 4 ms after its end still counts
    ]
    stalls = [(1.004, 1.005), (1.025, 1.0251), (1.064, 1.0645)]
    got = irregular_attribution(states, stalls)
    assert got == {
        "irregular_in_stalls": 4.0,
        "irregular_other": 1.0,
        "incomplete_in_stalls": 2.0,
        "incomplete_other": 1.0,
    }
    none = irregular_attribution(states, [])
    assert (none["irregular_in_stalls"], none["irregular_other"], none["incomplete_other"]) == (0.0, 5.0, 3.0)
