"""The daemon keeps the paper's motion below the safety puck's velocity fault limit VL2 (elbow and tool)
instead of letting the safety board idle the arm: lock-step over the CAN puck protocol against the emulated
safety puck, whose VL2 is lowered below what the paper's motion needs."""

from __future__ import annotations

import pytest

from wamrt.config import ProcessConfig, Scenario
from wamrt.experiment.lockstep import LockstepDaemon
from wamrt.experiment.runner import experiment_config, resolve_compensator, resolve_nominal, start_pose
from wamrt.protocol.properties import VELOCITY_SCALE, SafetyProp
from wamrt.settings import replace

VL2 = 0.6
"""m/s: well below the 0.985 m/s the elbow reaches along the paper's motion at its own timing."""


def _run(fraction: float, seconds: float = 6.0) -> tuple[LockstepDaemon, float, str]:
    scen = Scenario()
    base = experiment_config(scen, "smc", 500.0)
    cfg: ProcessConfig = replace(base, safety=replace(base.safety, task_speed_fraction=fraction))
    model, _ = resolve_nominal("identified")
    comp, _ = resolve_compensator("default")
    ld = LockstepDaemon(cfg, scen, model=model, compensator=comp, approach=False)
    # The puck's EEPROM: the host's start-up reloads VL2 from it (and reads it back).
    ld.plant.arm.safety.eeprom[int(SafetyProp.VL2)] = round(VL2 * VELOCITY_SCALE)
    fastest = 0.0
    try:
        ld.bring_up(start_pose(scen, model))
        for _ in range(round(seconds * 500.0)):
            ld.step()
            fastest = max(fastest, *ld.plant.world.elbow_and_tool_speed())
            if ld.daemon.mode == "fault":
                break
    finally:
        ld.close()
    return ld, fastest, ld.daemon.fault


def test_a_task_faster_than_vl2_is_slowed_below_it_and_does_not_fault() -> None:
    ld, fastest, fault = _run(0.9)
    assert ld.plant.host.vl2_m_s == pytest.approx(VL2, abs=1e-3)  # read from the puck at start-up
    assert ld.daemon.cycle.sequencer.time_scale == pytest.approx(0.9 * VL2 / 0.985, rel=0.01)
    assert fault == ""
    assert fastest < VL2, fastest


def test_at_its_own_timing_the_same_task_trips_the_safety_puck() -> None:
    """What the bound prevents (and that the check above can fail): the safety puck's velocity fault."""
    _, fastest, fault = _run(0.0)
    assert "velocity" in fault and fastest > VL2
