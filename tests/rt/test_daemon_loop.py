"""The daemon's own loop, lock-step against the emulated arm from its power-on (home) pose, with the default
configuration (identified model, compensator, HOSM observer, SMC): the approach and the return are joint-space
moves, free space shows no phantom force and no break-away jolt, idle publishes no force."""

from __future__ import annotations

import math

import pytest

from wamrt.compensator.artifacts import IDEAL_PLANT_IDENTIFIED_PATH, IDEAL_PLANT_NETWORK_PATH
from wamrt.config import IDEAL_PLANT, DaemonSettings, EmulatorSettings, ProcessConfig
from wamrt.experiment.lockstep import LockstepDaemon
from wamrt.model import linalg2 as la
from wamrt.model.kinematics import jacobian
from wamrt.rt.reference import STOP_S

HOME = (-2.0, 3.13)
"""The emulator's power-on pose (libbarrett's home), where the daemon activates the arm."""


def _run(ld: LockstepDaemon, seconds: float) -> list[dict[str, object]]:
    d = ld.daemon
    rows = []
    for _ in range(round(seconds * d.rate_hz)):
        ld.step()
        tr = ld.plant.truth()
        est = d.cycle.est
        assert est is not None
        rows.append(
            {
                "phase": d.cycle.task.phase,
                "q": tr.q,
                "qd": tr.qd,
                "f": tr.f_contact,
                "f_hat": est.f_ext_hat,
                "ref_xd": d.cycle.task.ref.xd,
                "moving": d.cycle.manager.controller.name == "move",
            }
        )
    return rows


@pytest.fixture(scope="module")
def loop_rows() -> list[dict[str, object]]:
    ld = LockstepDaemon(ProcessConfig())
    try:
        ld.bring_up(HOME)
        # approach (~2.9 s) + the paper (10 s) + stop + the return (~5.6 s) + the next paper's first 2 s
        rows = _run(ld, 22.0)
        assert ld.daemon.mode == "active", ld.daemon.fault
        return rows
    finally:
        ld.close()


def _free(rows: list[dict[str, object]]) -> list[dict[str, object]]:
    """Samples 0.2 s (100 cycles) or more away from any contact."""
    contact = [math.hypot(*r["f"]) > 1e-6 for r in rows]  # type: ignore[misc]
    out = []
    for i, r in enumerate(rows):
        lo, hi = max(0, i - 100), min(len(rows), i + 101)
        if not any(contact[lo:hi]):
            out.append(r)
    return out


def test_the_loop_runs_its_phases_and_moves_in_joint_space(loop_rows: list[dict[str, object]]) -> None:
    phases = [r["phase"] for r in loop_rows]
    seen = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    assert seen[:5] == ["approach", "paper", "stop", "return", "paper"]
    for r in loop_rows:
        assert r["moving"] == (r["phase"] in ("approach", "return")), r["phase"]
    assert any(math.hypot(*r["f"]) > 1.0 for r in loop_rows)  # it reached the surface  # type: ignore[misc]


def test_free_space_shows_no_phantom_force(loop_rows: list[dict[str, object]]) -> None:
    """No systematic force in free space (a 1 kg tool unknown to the model would show 9.8 N along z). The
    WAM-like plant's own floor is 0.64 / 0.6 N RMS: the ripple and the cable's ringing, which no model of
    (q, qd, qdd) represents (0.5 N on the ideal plant)."""
    free = _free(loop_rows)
    assert len(free) > 0.4 * len(loop_rows)
    for axis in (0, 1):
        rms = math.sqrt(sum(r["f_hat"][axis] ** 2 for r in free) / len(free))  # type: ignore[index]
        assert rms < 1.0, f"free-space force estimate RMS along {'xz'[axis]}: {rms:.2f} N"


def test_no_joint_breaks_away_faster_than_its_reference(loop_rows: list[dict[str, object]]) -> None:
    from wamrt.model import PlanarWamModel
    from wamrt.model.params import TRUE_PARAMS

    model = PlanarWamModel.from_params(TRUE_PARAMS)
    worst = 0.0
    for r in _free(loop_rows):
        qr = la.matvec(la.inv(jacobian(model, r["q"])), r["ref_xd"])  # type: ignore[arg-type]
        qd = r["qd"]
        worst = max(worst, abs(qd[0]) - abs(qr[0]), abs(qd[1]) - abs(qr[1]))  # type: ignore[index]
    assert worst < 0.5, f"a joint ran {worst:.2f} rad/s faster than its reference in free space"


def test_idle_publishes_no_force_and_activation_starts_the_observer_at_rest() -> None:
    """On the ideal plant, with its identified set and network: this is about the daemon's observer reset
    at activation, not the WAM-like arm's own settling on its cables after the brakes release."""
    ld = LockstepDaemon(
        ProcessConfig(
            emulator=EmulatorSettings(**IDEAL_PLANT),
            daemon=DaemonSettings(
                model=str(IDEAL_PLANT_IDENTIFIED_PATH), compensator=str(IDEAL_PLANT_NETWORK_PATH)
            ),
        )
    )
    try:
        ld.bring_up(HOME)
        ld.plant.arm.press("idle")
        for _ in range(200):
            ld.step()
        d = ld.daemon
        assert d.mode == "idle"
        est = d.cycle.est
        assert est is not None and est.f_ext_hat == (0.0, 0.0) and est.qd_hat == (0.0, 0.0)
        ld.plant.arm.press("activate")
        worst = 0.0
        for _ in range(100):  # the first 0.2 s after activation, the arm at its home pose
            ld.step()
            est = d.cycle.est
            assert est is not None
            worst = max(worst, abs(est.f_ext_hat[0]), abs(est.f_ext_hat[1]))
        assert d.mode == "active"
        assert worst < 2.0, worst
    finally:
        ld.close()


def test_an_operator_switch_during_a_move_takes_over_when_the_move_ends() -> None:
    ld = LockstepDaemon(ProcessConfig())
    try:
        ld.bring_up(HOME)
        d = ld.daemon
        ld.step(50)
        assert d.cycle.task.phase == "approach" and d.cycle.manager.controller.name == "move"
        d.set_controller("id")
        ld.step(10)
        assert d.controller_name == "id" and d.cycle.manager.controller.name == "move"
        while d.cycle.task.phase == "approach":
            ld.step()
        ld.step(2)
        assert d.cycle.manager.controller.name == "id"
        # gravity compensation leaves the arm to the operator: no move, even in a joint segment
        d.set_controller("gravity")
        paper_s = 10.0 / d.cycle.sequencer.time_scale  # the paper's motion, at the pace VL2 allows
        ld.step(round((paper_s + STOP_S + 0.5) * d.rate_hz))
        assert d.cycle.task.phase == "return" and d.cycle.manager.controller.name == "gravity"
    finally:
        ld.close()
