"""The robustness map: its grid, the divergence verdict, what it concludes, its determinism and the
command's refusals."""

from __future__ import annotations

import io
import json
import math

import pytest

from wamrt.cli import main
from wamrt.config import Scenario
from wamrt.experiment.compare import ENSEMBLE_STEP
from wamrt.experiment.progress import Progress
from wamrt.experiment.results_robustness import calibration_figures, calibration_section, robustness_section
from wamrt.experiment.robustness import (
    MIN_ENSEMBLE,
    MODEL_KINDS,
    Cell,
    Grid,
    divergence,
    findings,
    run_map,
)


def test_the_default_grid_has_three_values_per_axis_and_the_three_model_kinds():
    g = Grid()
    assert len(g.link_scale) >= 3 and min(g.link_scale) == 0.7 and max(g.link_scale) == 1.3
    assert len(g.friction_scale) >= 3 and min(g.friction_scale) == 0.5 and max(g.friction_scale) == 2.0
    assert len(g.payload_kg) >= 3 and min(g.payload_kg) == 0.0 and max(g.payload_kg) == 2.0
    assert set(g.models) == {"datasheet", "identified", "identified+network"} == set(MODEL_KINDS)
    cells = g.cells()
    assert len(cells) == 81 and len(set(cells)) == 81
    assert MODEL_KINDS["identified+network"] == ("identified", "default")
    assert MODEL_KINDS["identified"][1] is None and MIN_ENSEMBLE >= 8


def test_a_cell_sets_only_the_emulators_model_errors():
    base = Scenario()
    sc = Cell("identified", 1.3, 0.5, 2.0).scenario(base)
    e = sc.emulator
    assert (e.mass_scale, e.inertia_scale, e.friction_scale, e.payload_kg) == (1.3, 1.3, 0.5, 2.0)
    assert sc.controller == base.controller and sc.observer == base.observer
    assert sc.trajectory == base.trajectory and sc.impedance == base.impedance


def test_an_unknown_model_kind_or_an_empty_axis_is_refused(tmp_path):
    with pytest.raises(ValueError, match="unknown model kind 'exact'"):
        run_map(tmp_path, grid=Grid(models=("exact",)), ensemble=1, jobs=1)
    with pytest.raises(ValueError, match="payload_kg is empty"):
        run_map(tmp_path, grid=Grid(payload_kg=()), ensemble=1, jobs=1)


def _metrics(**kw):
    m = {
        "impedance_error_rms": [0.5, 1.0],
        "impedance_error_rms_initial": [0.5, 1.0],
        "joint_range": [[-2.09, -1.0], [0.5, 2.0]],
        "joint_speed_max": [1.0, 1.5],
    }
    m.update(kw)
    return m


@pytest.mark.parametrize(
    ("change", "reason"),
    [
        ({}, None),
        ({"impedance_error_rms": [math.nan, 1.0]}, "non-finite I_e"),
        ({"joint_range": [[-2.195, -1.0], [0.5, 2.0]]}, "q1 at its stop"),
        ({"joint_range": [[-2.0, -1.0], [0.5, 3.145]]}, "q2 at its stop"),
        ({"joint_speed_max": [1.0, 3.5]}, "q2 faster than 3 rad/s"),
        ({"impedance_error_rms": [150.0, 1.0]}, "I_e above 100 N"),
    ],
)
def test_divergence_names_the_first_sign_of_it(change, reason):
    got = divergence(_metrics(**change), q1_lower=-2.2)
    assert got == reason if reason is None else reason in got


def _stat(med, lo=None, hi=None, n=8):
    lo = med if lo is None else lo
    hi = med if hi is None else hi
    return {"median": med, "min": lo, "max": hi, "members": [n, n]}


def _cell(model, ls, fs, pl, ratio, smc_ie, id_ie, smc_div=0, id_div=0, reason="q1 at its stop"):
    def ctrl(ie, div):
        return {
            "impedance_error_rms": _stat(ie),
            "impedance_error_rms_initial": _stat(ie),
            "impedance_error_rms_first_contact": _stat(ie),
            "force_estimate_rms_error": _stat([0.3, 0.3]),
            "diverged": div,
            "diverged_reasons": [reason] if div else [],
        }

    return {
        "params": {"model": model, "link_scale": ls, "friction_scale": fs, "payload_kg": pl},
        "members": 8,
        "smc": ctrl(smc_ie, smc_div),
        "id": ctrl(id_ie, id_div),
        "ratio": _stat(ratio),
        "ratio_initial": _stat(ratio),
        "ratio_first_contact": _stat(ratio),
    }


def _data(cells):
    return {
        "grid": {
            "link_scale": [1.0, 1.3],
            "friction_scale": [1.0],
            "payload_kg": [0.0],
            "models": ["identified"],
        },
        "model_kinds": {"identified": {"nominal": "identified", "compensator": "none"}},
        "ensemble": 8,
        "offset_step_rad": ENSEMBLE_STEP,
        "seed": 0,
        "duration_s": 10.0,
        "rate_hz": 500.0,
        "limits": {"ratio": 0.5, "smc_impedance_error_n": 2.0, "ie_diverged_n": 100.0},
        "cells": cells,
    }


def test_findings_say_where_the_claim_holds_and_where_id_diverges():
    data = _data(
        [
            _cell("identified", 1.0, 1.0, 0.0, [0.4, 0.45], [0.5, 1.0], [1.2, 2.4]),
            _cell("identified", 1.3, 1.0, 0.0, [0.4, 0.9], [1.5, 2.5], [4.0, 3.0], id_div=3),
        ]
    )
    f = findings(data)
    assert f["claim_holds"] == [data["cells"][0]["params"]]
    assert f["claim_holds_one_axis"] == [{**data["cells"][1]["params"], "axis": "x"}]
    assert f["smc_below_2n_cells"] == 1 and f["smc_below_2n_cells_every_member"] == 1
    along = f["smc_below_2n_along_axes"]["identified"]["link_scale"]
    assert along == {"values": [1.0, 1.3], "smc_below_2n": [1.0], "all": False}
    assert f["smc_below_2n_largest_error"] == data["cells"][0]["params"]
    assert [c["link_scale"] for c in f["diverged"]["id"]] == [1.3] and f["diverged"]["smc"] == []
    assert f["diverged"]["id"][0]["members"] == 3
    data["findings"] = f
    page = "\n".join(robustness_section(data, "results/robustness"))
    assert "holds in 1 of 2 cells" in page
    assert "The inverse-dynamics controller ran a joint into its stop in 1 cells" in page
    assert "The inverse-dynamics controller went unstable in no cell" in page
    assert "The SMC went unstable in no cell" in page
    assert f["unstable"] == {"id": [], "smc": []}
    assert "links x1, friction x1, payload 0 kg" in page


def test_instability_is_told_apart_from_a_joint_at_its_stop():
    data = _data(
        [
            _cell(
                "identified", 1.0, 1.0, 0.0, [0.9, 0.9], [0.5, 1.0], [1.2, 2.4], id_div=2, reason="non-finite"
            ),
            _cell("identified", 1.3, 1.0, 0.0, [0.9, 0.9], [0.5, 1.0], [1.2, 2.4], id_div=8),
        ]
    )
    data["findings"] = f = findings(data)
    assert [u["link_scale"] for u in f["unstable"]["id"]] == [1.0]
    assert len(f["diverged"]["id"]) == 2
    page = "\n".join(robustness_section(data, "results/robustness"))
    assert "The inverse-dynamics controller went unstable in 1 cells: `identified` links x1" in page
    assert "ran a joint into its stop in 1 cells: payload 0 kg: 1 cells (8 members)" in page
    assert "(`identified` links x1.3, friction x1, payload 0 kg)" in page


def _payload_map(calibrated, cells):
    data = _data(cells)
    data["grid"] = {**data["grid"], "link_scale": [1.0], "payload_kg": [0.0, 2.0]}
    data["gravity_calibration"] = calibrated
    data["findings"] = findings(data)
    return data


def test_the_calibrated_map_is_set_beside_the_uncalibrated_one_per_payload():
    off = _payload_map(
        False,
        [
            _cell("identified", 1.0, 1.0, 0.0, [0.9, 0.9], [1.0, 2.0], [1.0, 1.2]),
            _cell("identified", 1.0, 1.0, 2.0, [1.0, 1.0], [9.0, 20.0], [9.5, 19.0], smc_div=8, id_div=8),
        ],
    )
    on = _payload_map(
        True,
        [
            _cell("identified", 1.0, 1.0, 0.0, [0.9, 0.9], [1.1, 2.1], [1.0, 1.3]),
            _cell("identified", 1.0, 1.0, 2.0, [0.4, 0.45], [1.5, 1.9], [4.0, 4.2]),
        ],
    )
    rows = calibration_figures(off, on)
    assert [r["payload_kg"] for r in rows] == [0.0, 2.0]
    heavy = rows[1]
    assert heavy["off"]["smc_at_stop"] == 1 and heavy["off"]["id_at_stop"] == 1
    assert heavy["on"]["smc_at_stop"] == 0 and heavy["on"]["smc_ie"] == [1.5, 1.9]
    page = "\n".join(calibration_section(off, on, "results/robustness_calibrated"))
    assert "| 2 | 0 of 1 | 1 / 1 -> 0 / 0 of 1 | 9 / 20 -> 1.5 / 1.9 | 9.5 / 19 -> 4 / 4.2 |" in page
    assert "holds in 1 of 2 cells with the calibration (0 without)" in page
    assert "Calibrations that failed: 0 of 2 cells." in page
    # two maps that are not the same map with and without the calibration are refused
    with pytest.raises(ValueError, match="differ in seed"):
        calibration_figures(off, {**on, "seed": 1})
    with pytest.raises(ValueError, match="without the gravity calibration"):
        calibration_figures(on, off)


def _tiny(tmp_path, name, jobs, progress=None):
    grid = Grid(link_scale=(1.0, 1.3), friction_scale=(1.0,), payload_kg=(0.0,), models=("identified",))
    run_map(
        tmp_path / name,
        grid=grid,
        ensemble=2,
        jobs=jobs,
        duration=2.1,
        rate_hz=250.0,
        plots=False,
        seed=3,
        progress=progress,
    )
    data = json.loads((tmp_path / name / "robustness.json").read_text())
    prov = data.pop("provenance")
    assert prov["commit"] is not None and prov["date"] and prov["machine"]["cpus"] >= 1
    return json.dumps(data, indent=2, allow_nan=True)


def test_the_map_is_deterministic_on_a_tiny_grid(tmp_path):
    log = io.StringIO()
    shown = Progress(99, "robustness map", "members", stream=log)  # the run corrects the total
    a, b = _tiny(tmp_path, "a", 1), _tiny(tmp_path, "b", 1, progress=shown)
    assert a == b  # byte for byte, whether its progress is shown or not
    assert log.getvalue().splitlines()[-1].startswith("robustness map: 4/4 members (100 %)")
    data = json.loads(a)
    assert len(data["cells"]) == 2 and data["seed"] == 3 and data["ensemble"] == 2
    c = data["cells"][1]
    assert c["params"]["link_scale"] == 1.3 and c["members"] == 2
    assert c["smc"]["impedance_error_rms"]["members"] == [2, 2]
    assert "wall" not in a  # nothing that differs between runs


@pytest.mark.slow
def test_a_calibrated_map_removes_the_payloads_phantom_force(tmp_path):
    """With a 1 kg tool the uncalibrated observer reads m g along z as contact; the map with --calibrate
    gives both controllers the gravity the procedure measures on that plant, and the phantom goes."""
    grid = Grid(link_scale=(1.0,), friction_scale=(1.0,), payload_kg=(1.0,), models=("identified",))
    figs = {}
    from wamrt.calibration.cell import calibrated_nominal

    for name, calibrate in (("off", None), ("on", calibrated_nominal)):
        data = run_map(
            tmp_path / name,
            grid=grid,
            ensemble=1,
            jobs=1,
            duration=2.1,
            rate_hz=250.0,
            plots=False,
            calibrate=calibrate,
        )
        assert data["gravity_calibration"] is (calibrate is not None)
        figs[name] = data["cells"][0]["smc"]["force_estimate_rms_error"]["median"]
    assert figs["off"][1] > 5.0, figs  # most of m g = 9.8 N
    assert figs["on"][1] < 0.3 * figs["off"][1], figs


def test_a_cell_whose_calibration_fails_is_diverged_with_the_reason(monkeypatch):
    import wamrt.calibration.lockstep as lockstep
    from wamrt.calibration import cell as cell_calibration
    from wamrt.config import Scenario
    from wamrt.experiment import robustness
    from wamrt.gravity.fit import CalibrationError

    calls = []

    def fails(*args, **kw):
        calls.append(1)
        raise CalibrationError("the arm stopped during the calibration: q1 at its stop")

    monkeypatch.setattr(lockstep, "calibrate_lockstep", fails)
    monkeypatch.setattr(cell_calibration, "_CALIBRATIONS", {})
    cell = robustness.Cell("identified", 1.3, 1.0, 2.0)
    for k in range(2):
        m = robustness.run_cell_member(
            cell, k, Scenario(), 2.1, 250.0, 0, calibrate=cell_calibration.calibrated_nominal
        )
        for name in robustness.CONTROLLERS:
            assert m[name]["diverged"].startswith("calibration failed (the arm stopped"), m
            assert all(math.isnan(v) for v in m[name]["impedance_error_rms"])
        assert all(math.isnan(v) for v in m["ratio"])
    assert len(calls) == 1  # the cell's plant is calibrated once per process


@pytest.mark.slow
def test_the_map_does_not_depend_on_the_number_of_workers(tmp_path):
    assert _tiny(tmp_path, "one", 1) == _tiny(tmp_path, "two", 2)


@pytest.mark.parametrize(
    ("argv", "reason"),
    [
        (["--robustness", "--ensemble", "4"], "at least 8 members"),
        (["--robustness", "--compare"], "separate commands"),
        (["--pairing", "paper"], "--pairing needs --compare"),
        (["--compare", "--jobs", "2"], "--jobs needs --robustness"),
        (["--small-ensemble-for-tests"], "needs --robustness"),
        (["--robustness", "--nominal", "datasheet"], "--nominal does not apply to --robustness"),
        (["--robustness", "--observer", "gmo"], "--observer does not apply"),
        (["--ensemble", "3"], "--ensemble needs --compare or --robustness"),
        (["--calibrate"], "--calibrate needs --robustness"),
        (["--robustness", "--gravity-calibration", "cal.json"], "--calibrate calibrates each cell"),
    ],
)
def test_bad_robustness_arguments_exit_2_with_a_reason(argv, reason, tmp_path, capsys):
    assert main(["experiment", "--out", str(tmp_path / "x"), *argv]) == 2
    assert reason in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["--compare", "--pairing", "ideal"],
        ["--robustness", "--jobs", "0"],
        ["--robustness", "--ensemble", "x"],
    ],
)
def test_malformed_values_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(["experiment", *argv])
    assert e.value.code == 2
    assert "error: argument" in capsys.readouterr().err


def test_the_calibration_package_registers_the_maps_calibrate_hook(monkeypatch):
    """--calibrate runs wamrt.calibration's procedure, a layer above the map: the calibration command's
    registration plugs it in; without it, --calibrate is refused with the reason."""
    from wamrt.calibration.cell import calibrated_nominal
    from wamrt.cli import build_parser
    from wamrt.experiment import cli as experiment_cli

    monkeypatch.setattr(experiment_cli, "CELL_CALIBRATION", None)
    with pytest.raises(ValueError, match=r"--calibrate needs the wamrt\.calibration package"):
        experiment_cli._cell_calibration()
    build_parser()
    assert experiment_cli._cell_calibration() is calibrated_nominal
