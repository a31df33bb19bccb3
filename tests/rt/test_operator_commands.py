"""The operator's commands through the daemon, lock-step over the CAN puck protocol against the emulated
arm: E-stop, idle and activate as a WAM's safety board allows them, and refusals that change nothing."""

from __future__ import annotations

import pytest

from wamrt.config import ProcessConfig
from wamrt.experiment.lockstep import LockstepDaemon
from wamrt.protocol.properties import SafetyMode
from wamrt.rt.commands import RequestRejectedError


def _active() -> LockstepDaemon:
    ld = LockstepDaemon(ProcessConfig())
    ld.bring_up((-2.0, 3.13))
    ld.step(100)
    assert ld.daemon.mode == "active"
    return ld


def test_estop_sends_zero_torque_at_once_and_latches_until_the_pendant_releases_it() -> None:
    ld = _active()
    try:
        d = ld.daemon
        r = d.estop()
        assert r["mode"] == "fault" and "estop" in r["fault"]
        ld.step()
        assert d.cycle.tau == (0.0, 0.0)  # the first cycle after the request
        ld.step(30)
        assert ld.plant.arm.safety.mode == SafetyMode.ESTOP  # the host's SET MODE = 0 reached the board
        assert d.mode == "fault"
        # While the board is in E-stop a reset cannot bring the arm back: start-up waits for the board.
        with pytest.raises(RequestRejectedError, match="reset the fault first"):
            d.set_controller("id")
        ld.plant.arm.press("release")
        d.reset_fault()
        ld.step(1500)
        assert d.mode == "idle"
        ld.plant.arm.press("activate")
        ld.step(50)
        assert d.mode == "active"
    finally:
        ld.close()


def test_idle_stops_the_controller_and_the_board_follows_activate_from_idle_needs_the_pendant() -> None:
    ld = _active()
    try:
        d = ld.daemon
        assert d.idle()["mode"] == "idle"
        ld.step()
        assert d.mode == "idle" and d.cycle.task.phase == "none"
        ld.step(40)  # the safety poll (50 ms) sees the board idle
        assert ld.plant.arm.safety.mode == SafetyMode.IDLE and d.driver is not None
        assert d.driver.safety_mode == SafetyMode.IDLE
        r = d.activate()  # a host's activate: the board ignores it
        ld.step(40)
        assert r["safety"] == "idle" and d.mode == "idle"
        assert ld.plant.arm.safety.refused_mode_sets >= 1
        ld.plant.arm.press("activate")
        ld.step(40)
        assert d.mode == "active"
    finally:
        ld.close()


def test_an_idle_the_board_did_not_follow_is_withdrawn_by_activate() -> None:
    """The daemon's own idle holds even while the board still reports active; activate resumes at once."""
    ld = _active()
    try:
        d = ld.daemon
        d.idle()
        ld.plant.arm.press("activate")  # the board is active again before the daemon's next poll
        ld.step(5)
        assert d.mode == "idle"
        d.activate()
        ld.step(40)
        assert d.mode == "active"
    finally:
        ld.close()


def test_idle_and_activate_need_the_bus_session() -> None:
    ld = LockstepDaemon(ProcessConfig())
    try:
        with pytest.raises(RequestRejectedError, match="bus session"):
            ld.daemon.idle()
        assert ld.daemon.mode == "disconnected"
    finally:
        ld.close()
