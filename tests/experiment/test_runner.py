"""End-to-end: a short lock-step experiment writes metrics.json with the interface keys, a trace and plots."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wamrt.config import ConfigError, Scenario
from wamrt.experiment.runner import load_trace, run_experiment

REQUIRED = (
    "controller",
    "observer",
    "scenario",
    "rate_hz",
    "duration_s",
    "cycles",
    "wall_time_s",
    "realtime_factor",
    "frames_per_cycle",
    "impedance_error_rms",
    "impedance_error_rms_est",
    "force_peak",
    "force_rms",
    "force_estimate_rms_error",
    "velocity_estimate_rms_error",
    "position_error_rms_free",
    "chattering_index",
    "torque_rms",
)
PAIRS = REQUIRED[9:]


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("exp")
    # 2.5 s: free motion, first contact near 1.7 s and half a second of the contact phase.
    m = run_experiment(Scenario(), "smc", "truth", 2.5, out, seed=0, nominal="datasheet", compensator=None)
    return out, m


def test_metrics_json_has_interface_keys(short_run):
    out, _ = short_run
    disk = json.loads((out / "metrics.json").read_text())
    for key in REQUIRED:
        assert key in disk, key
    for key in PAIRS:
        assert len(disk[key]) == 2, key
    assert disk["controller"] == "smc"
    assert disk["observer"] == "truth"
    assert disk["cycles"] == 1250
    assert disk["rate_hz"] == 500.0
    assert disk["scenario"]["emulator"]["surface_x"] == 0.08


def test_short_run_values_are_physical(short_run):
    _, m = short_run
    assert m["first_contact_s"] is not None and 1.4 < m["first_contact_s"] < 2.2
    # The impedance target with K_d = 200 N/m against a 2000 N/m surface, 2 cm past the face, holds
    # 200 x 2000 / 2200 x 0.02 = 3.6 N; the impact on the way in overshoots it (8.9 N measured, lock-step).
    assert 3.6 < m["force_peak"][0] < 10.0
    assert all(math.isfinite(v) for v in m["impedance_error_rms"])
    # The truth pseudo-observer is exact.
    assert max(m["velocity_estimate_rms_error"]) < 1e-12
    assert max(m["force_estimate_rms_error"]) < 1e-12
    # Free-space tracking: 1.1 / 1.5 mm measured (the cable's stretch, which the motor encoders cannot see)
    assert max(m["position_error_rms_free"]) < 0.005
    # Lock-step in process runs well faster than real time (14x measured; wamrt bench prints the figure)
    assert m["realtime_factor"] > 3.0


def test_trace_and_plots_written(short_run):
    out, m = short_run
    cols, _ = load_trace(out / "trace.npz")
    assert len(cols["t"]) == m["cycles"]
    assert np.allclose(np.diff(cols["t"]), 0.002)
    for name in ("fig06_force_error_x", "fig08_cartesian_reference", "fig09_joint_reference"):
        assert (out / f"{name}.png").stat().st_size > 1000
        assert m["plots"][name] == f"{name}.png"


def test_run_is_deterministic():
    a = run_experiment(Scenario(), "id", "truth", 0.4, None, seed=0, nominal="datasheet", compensator=None)
    b = run_experiment(Scenario(), "id", "truth", 0.4, None, seed=0, nominal="datasheet", compensator=None)
    assert a["torque_rms"] == b["torque_rms"]
    assert a["position_error_rms_free"] == b["position_error_rms_free"]


def test_bad_arguments_raise():
    with pytest.raises(ConfigError, match="unknown controller"):
        run_experiment(Scenario(), "pid", "truth", 0.1, None, compensator=None)
    with pytest.raises(ConfigError, match="unknown observer"):
        run_experiment(Scenario(), "smc", "kalman", 0.1, None, compensator=None)
    with pytest.raises(ConfigError, match="unknown bus"):
        run_experiment(Scenario(), "smc", "truth", 0.1, None, bus="tcp", compensator=None)
    with pytest.raises(ConfigError, match="duration"):
        run_experiment(Scenario(), "smc", "truth", -1.0, None, compensator=None)


def test_partial_truth_observers_replace_exactly_one_estimate():
    """Diagnosis aids: the HOSM observer with its force (or its velocity) taken from the plant."""
    from wamrt.cli import build_parser

    for kind in ("truth-force", "truth-velocity"):  # offered by the command line
        assert build_parser().parse_args(["experiment", "--observer", kind]).observer == kind
    runs = {
        kind: run_experiment(Scenario(), "smc", kind, 2.5, None, seed=0, plots=False)
        for kind in ("hosm", "truth-force", "truth-velocity")
    }
    hosm, tf, tv = runs["hosm"], runs["truth-force"], runs["truth-velocity"]
    assert max(tf["force_estimate_rms_error"]) < 1e-9 < min(tf["velocity_estimate_rms_error"])
    assert max(tv["velocity_estimate_rms_error"]) < 1e-9 < min(tv["force_estimate_rms_error"])
    assert min(hosm["force_estimate_rms_error"]) > 1e-3 and min(hosm["velocity_estimate_rms_error"]) > 1e-4
    assert tf["observer"] == "truth-force" and tv["observer"] == "truth-velocity"
