"""The comparison's ensemble (start-pose offsets, per-check spread) and the results page built from it."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wamrt.config import Scenario
from wamrt.experiment.compare import ENSEMBLE_STEP, RUNS, compare, ensemble_summary
from wamrt.experiment.results_doc import render
from wamrt.experiment.runner import compensator_training_report, load_trace, run_experiment


def test_start_offset_moves_only_the_plants_start(tmp_path):
    kw = dict(seed=0, nominal="datasheet", compensator=None, plots=False)
    run_experiment(Scenario(), "gravity", "truth", 0.02, tmp_path / "a", **kw)
    m = run_experiment(Scenario(), "gravity", "truth", 0.02, tmp_path / "b", start_offset=(1e-4, -2e-4), **kw)
    a, _ = load_trace(tmp_path / "a" / "trace.npz")
    b, _ = load_trace(tmp_path / "b" / "trace.npz")
    assert b["q_1"][0] - a["q_1"][0] == pytest.approx(1e-4, abs=1e-12)
    assert b["q_2"][0] - a["q_2"][0] == pytest.approx(-2e-4, abs=1e-12)
    assert b["ref_x_1"] == a["ref_x_1"]
    assert m["start_offset_rad"] == [1e-4, -2e-4]


def test_ensemble_summary_reports_median_range_and_passes():
    def member(r, ok, w):
        return {
            "ratio": {"value": [r, 2 * r], "limit": 0.5, "ok": ok},
            "wall": {"value": w, "limit": 5.0, "ok": True},
            "vs_gmo": {"value": [r, r], "baseline": [1.0, 1.0], "ok": True},
        }

    s = ensemble_summary([member(0.4, True, 1.0), member(0.9, False, 2.0), member(0.6, False, 3.0)])
    assert s["members"] == 3 and s["offset_step_rad"] == ENSEMBLE_STEP
    r = s["checks"]["ratio"]
    assert r["values"] == [[0.4, 0.8], [0.9, 1.8], [0.6, 1.2]]
    assert r["median"] == pytest.approx([0.6, 1.2]) and r["min"] == [0.4, 0.8] and r["max"] == [0.9, 1.8]
    assert r["passed"] == 1 and r["limit"] == 0.5
    assert s["checks"]["wall"]["median"] == [2.0] and s["checks"]["wall"]["passed"] == 3
    assert s["checks"]["vs_gmo"]["limit"] is None  # each member's own baseline


@pytest.mark.slow
def test_compare_with_an_ensemble_writes_the_spread_and_the_results_page(tmp_path):
    out = tmp_path / "cmp"
    done = []
    summary = compare(
        Scenario(),
        out,
        duration=0.3,
        observer="truth",
        nominal="datasheet",
        compensator=None,
        runs=RUNS[:2],
        ensemble=3,
        progress=lambda k, n: done.append((k, n)),
    )
    assert done == [(1, 3), (2, 3), (3, 3)]  # member 0 included
    disk = json.loads((out / "summary.json").read_text())
    ens = disk["ensemble"]
    assert ens["members"] == 3
    # 0.3 s has no contact phase (the I_e ratio is inf); the wall time differs per member.
    assert len(ens["checks"]["smc_vs_id_impedance_error_ratio"]["values"]) == 3
    vals = np.array(ens["checks"]["wall_time_s"]["values"])
    assert vals.shape == (3,) and np.all(vals > 0.0)
    assert vals[0] == summary["checks"]["wall_time_s"]["value"]
    e = ens["checks"]["wall_time_s"]
    assert e["min"][0] <= e["median"][0] <= e["max"][0] and e["passed"] == 3
    page = render(disk, "cmp")
    assert "## Spread over an ensemble of 3 runs" in page
    assert "| wall_time_s |" in page.split("## Spread")[1]
    with pytest.raises(ValueError, match="ensemble"):
        compare(Scenario(), out, duration=0.1, compensator=None, runs=RUNS[:1], ensemble=0)


def test_results_page_shows_the_compensation_report():
    rep = {
        "stick_speed_rad_s": 0.02,
        "stiction_fraction": [0.03, 0.05],
        "moving": {"datasheet": [0.8, 0.4], "identified_coulomb": [0.04, 0.03], "plant": [0.01, 0.01]},
        "all": {"datasheet": [0.8, 0.4], "identified_coulomb": [0.06, 0.09], "plant": [0.04, 0.07]},
        "stiction": {"datasheet": [0.4, 0.5], "identified_coulomb": [0.3, 0.4], "plant": [0.2, 0.3]},
        "compensation": {"identified_coulomb": {"reduction": [0.7, 0.64], "datasheet_ratio": [73.5, 33.9]}},
    }
    summary = {
        "smc": {
            "controller": "smc",
            "observer": "hosm",
            "nominal_model": "identified",
            "compensator": "compensator.json",
            "duration_s": 10.0,
            "rate_hz": 500.0,
            "wall_time_s": 1.0,
        },
        "compensation": rep,
    }
    page = render(summary, "results")
    assert "## Torque compensation" in page
    assert "| the emulator's own model (floor) | 0.01 / 0.01 | 0.04 / 0.07 | 0.2 / 0.3 |" in page
    assert "| identified_coulomb | 70.0 % / 64.0 % | 73.5 / 33.9 |" in page
    # The shipped network carries its own report (written by ``wamrt train``).
    shipped = compensator_training_report("default")
    assert shipped is not None and {"moving", "all", "compensation"} <= set(shipped)
    assert compensator_training_report("none") is None
    assert compensator_training_report("/nonexistent/net.json") is None
