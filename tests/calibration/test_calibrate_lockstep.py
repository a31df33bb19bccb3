"""``wamrt calibrate``'s procedure lock-step on the daemon's cycle, with a tool the controllers do not know
(``[emulator] payload_kg``): the free-space force estimate over the daemon's whole task loop before and
after; the payload watch; the daemon's pose commands; the daemon refusing a bad calibration file."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from wamrt.calibration.lockstep import calibrate_lockstep, free_space_force
from wamrt.calibration.procedure import ProcedureSettings
from wamrt.config import ConfigError, EmulatorSettings, ProcessConfig, Scenario
from wamrt.experiment.runner import resolve_compensator, resolve_nominal
from wamrt.gravity.calfile import calibrated_model, load_calibration
from wamrt.rt.payload_watch import PayloadWatch
from wamrt.settings import replace

LOOP_S = 40.0
"""The daemon's task from the power-on pose: approach, the paper's motion, stop, return, the paper's again."""
G = 9.81


@pytest.fixture(scope="module")
def nominal() -> tuple[Any, Any]:
    model, _ = resolve_nominal("identified")
    comp, _ = resolve_compensator("default")
    return model, comp


@pytest.fixture(scope="module")
def baseline(nominal: tuple[Any, Any]) -> dict[str, Any]:
    """No tool, no calibration: the observer's own free-space error over the loop."""
    model, comp = nominal
    r = free_space_force(Scenario(), model, comp, LOOP_S)
    print(f"0 kg, nominal: RMS x {r['rms_n'][0]:.3f} N, z {r['rms_n'][1]:.3f} N")
    return r


@pytest.mark.parametrize("kg", [1.0, 2.0])
def test_calibration_removes_the_phantom_payload_force(
    kg: float, nominal: tuple[Any, Any], baseline: dict[str, Any], tmp_path: Path
) -> None:
    model, comp = nominal
    scenario = Scenario(emulator=EmulatorSettings(payload_kg=kg))
    cal = calibrate_lockstep(scenario, model, comp, settings=ProcedureSettings(hold_s=2.0))
    cal.write(tmp_path / "gravity.json")
    loaded = load_calibration(tmp_path / "gravity.json")
    assert loaded.moments == cal.moments and len(loaded.poses) == 6
    before = free_space_force(scenario, model, comp, LOOP_S)
    after = free_space_force(scenario, calibrated_model(model, loaded.moments), comp, LOOP_S)
    print(
        f"{kg:g} kg: before RMS x {before['rms_n'][0]:.3f} N, z {before['rms_n'][1]:.3f} N; "
        f"after RMS x {after['rms_n'][0]:.3f} N, z {after['rms_n'][1]:.3f} N; fit residual RMS "
        f"{cal.residual_rms[0]:.3f}, {cal.residual_rms[1]:.3f} N m"
    )
    for r in (before, after):
        assert r["fault"] == "" and r["contact_peak_n"] == 0.0
        assert {"approach", "paper", "stop", "return"} <= set(r["phases"])
    assert before["rms_n"][1] > 0.8 * kg * G  # the phantom force: about m g along z
    # After: back near the observer's own free-space error without a tool (its floor); what remains grows
    # with the tool's mass (measured on the WAM-like plant: 0.26-0.35 N a kg an axis, which gravity alone
    # does not explain: the tool's inertia is not in the model): at most 0.45 N a kg an axis.
    for axis in (0, 1):
        assert after["rms_n"][axis] <= baseline["rms_n"][axis] + 0.45 * kg, (axis, after, baseline)
    assert abs(after["mean_n"][1]) < 0.1 * kg * G


def test_payload_watch_flags_a_persistent_free_space_force_only() -> None:
    w = PayloadWatch()
    for k in range(1000):  # 2 s at 500 Hz in a joint-space move, a 1 kg tool unknown
        w.update(k * 0.002, -9.8, True)
    assert w.change_n == pytest.approx(-9.8)
    q = PayloadWatch()
    for k in range(1000):  # the same force in contact (not free space), or a short transient in free space
        q.update(k * 0.002, -9.8, False)
        q.update(k * 0.002, -9.8 if k % 400 < 200 else 0.0, True)
    assert math.isnan(q.change_n)
    for k in range(1000, 1600):  # quiet free space clears a raised flag
        w.update(k * 0.002, 0.2, True)
    assert math.isnan(w.change_n)


@pytest.mark.parametrize("kg", [0.0, 1.0])
def test_the_cycle_flags_a_payload_in_the_task_loop_and_not_without(
    kg: float, nominal: tuple[Any, Any]
) -> None:
    from wamrt.calibration.lockstep import HOME_Q, free_space_scenario, lockstep_config
    from wamrt.experiment.plant import make_plant
    from wamrt.rt.build import build_cycle

    model, comp = nominal
    sc = free_space_scenario(Scenario(emulator=EmulatorSettings(payload_kg=kg)))
    plant = make_plant(sc, 500.0)
    try:
        cycle = build_cycle(lockstep_config(sc), model, None, comp)
        plant.place(HOME_Q)
        cycle.driver = plant.driver
        cycle.supervisor.connected()
        flagged = []
        for k in range(round(LOOP_S * 500)):
            cycle.step((k + 1) * 0.002)
            plant.advance()
            flagged.append(not math.isnan(cycle.payload.change_n))
    finally:
        plant.close()
    print(f"{kg:g} kg: flagged in {sum(flagged)} of {len(flagged)} cycles")
    if kg:
        assert any(flagged) and cycle.payload.change_n < -0.5 * kg * G
    else:
        assert not any(flagged)


def test_the_daemon_refuses_a_bad_calibration_file_at_start(tmp_path: Path) -> None:
    from wamrt.rt.service import daemon_model
    from wamrt.validate import artifact_problems

    bad = tmp_path / "gravity.json"
    bad.write_text(
        json.dumps({"format": "wamrt-gravity-calibration", "version": 1, "moments": {"w1": [1, 2]}})
    )
    cfg = ProcessConfig()
    cfg = replace(cfg, daemon=replace(cfg.daemon, gravity_calibration=str(bad)))
    with pytest.raises(ConfigError, match=r"daemon.gravity_calibration: .*gravity.json: moments"):
        daemon_model(cfg)
    assert any("gravity.json: moments" in p for p in artifact_problems(cfg))
    good = tmp_path / "good.json"
    good.write_text(json.dumps({"format": "wamrt-gravity-calibration", "version": 1,
                                "moments": {"w1": [0.5, 12.0], "w2": [-0.3, 1.5]}}))  # fmt: skip
    cfg = replace(cfg, daemon=replace(cfg.daemon, gravity_calibration=str(good)))
    assert daemon_model(cfg).params.name.endswith("+gravcal")


def test_the_free_space_figure_splits_by_the_tasks_phase() -> None:
    from wamrt.calibration.lockstep import rms_by_phase

    events = [{"t": 0.0, "phase": "approach"}, {"t": 1.0, "phase": "paper"}]
    got = rms_by_phase([0.0, 0.5, 1.0, 1.5], [1.0, -1.0, 2.0, -2.0], [0.0, 0.0, 3.0, 4.0], events)
    assert got == {"approach": [1.0, 0.0], "paper": [2.0, math.sqrt(12.5)]}


def test_a_tool_too_heavy_for_the_poses_fails_naming_the_poses_held_far_off(nominal: tuple[Any, Any]) -> None:
    """2 kg on 30 % heavier links: J2 saturates at its 25 N m limit at the second pose, the arm falls onto
    q1's stop, and the daemon stops it at the workspace floor on the way on. The error says so, pose by
    pose, instead of only the daemon's last reason."""
    from wamrt.gravity.fit import CalibrationError

    model, comp = nominal
    em = replace(EmulatorSettings(), payload_kg=2.0, mass_scale=1.3, inertia_scale=1.3)
    with pytest.raises(CalibrationError) as e:
        calibrate_lockstep(Scenario(emulator=em), model, comp)
    text = str(e.value)
    assert text.startswith("the arm stopped during the calibration: workspace limit")
    assert "before that, pose 2 was held at [-2.19" in text, text
    held = re.search(r"pose 2 was held at .*? with \[\+(\d+\.\d+),", text)
    assert held and float(held.group(1)) > 24.5, text  # J2's 25 N m limit, less the compensator's part
    assert "a joint at its torque limit" in text, text
