"""The daemon's logic, lock-step against the emulated arm over a virtual bus: bumpless switching, ramped
impedance, the energy tank, faults and request validation."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from wamrt.config import DaemonSettings, ImpedanceLimits, LoopSettings, ProcessConfig
from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.experiment.lockstep import LockstepDaemon
from wamrt.model import TRUE_PARAMS, PlanarWamModel, inverse_kinematics
from wamrt.protocol.properties import SafetyProp
from wamrt.rt.commands import RequestRejectedError
from wamrt.trajectory import PaperTrajectory

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)
Q_START = inverse_kinematics(MODEL, PaperTrajectory().sample(0.0).x)


def make(
    rate: float = 500.0,
    tank: bool = False,
    controller: str = "smc",
    tank_j: tuple[float, float] = (0.05, 0.2),
) -> LockstepDaemon:
    # A small tank (initial, max J), so that random stiffness increases really exhaust it.
    limits = (
        ImpedanceLimits(energy_tank=True, tank_initial_j=tank_j[0], tank_max_j=tank_j[1])
        if tank
        else ImpedanceLimits()
    )
    cfg = ProcessConfig(
        loop=LoopSettings(rate_hz=rate),
        daemon=DaemonSettings(controller=controller),
        impedance_limits=limits,
    )
    ld = LockstepDaemon(cfg)
    ld.bring_up(Q_START)
    return ld


def run_into_contact(ld: LockstepDaemon) -> None:
    """Approach (0.5 s) + phase 1 (2 s) + about 0.5 s of sliding on the surface: until the tool is 1 mm into
    it, within 3.6 s (the cable drive's stretch leaves the WAM-like arm a few tenths of a second later
    than the ideal one)."""
    ld.step(round(3.0 * ld.daemon.rate_hz))
    for _ in range(round(0.6 * ld.daemon.rate_hz)):
        if ld.plant.truth().penetration > 0.001:
            break
        ld.step()
    assert ld.daemon.mode == "active", ld.daemon.fault
    assert ld.plant.truth().penetration > 0.001


def torques_while(ld: LockstepDaemon, n: int) -> list[tuple[float, float]]:
    out = []
    for _ in range(n):
        ld.step()
        out.append(ld.daemon.cycle.manager.tau)
    return out


def max_step(taus: list[tuple[float, float]]) -> float:
    return max(max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in itertools.pairwise(taus))


def test_activation_runs_the_controller_and_reaches_contact():
    ld = make()
    try:
        ld.step(5)
        assert ld.daemon.mode == "active"
        run_into_contact(ld)
        f = ld.plant.truth().f_contact
        assert f[0] < -1.0  # the surface pushes back
        assert ld.daemon.cycle.est is not None
        assert ld.daemon.cycle.est.f_ext_hat[0] < 0.0
    finally:
        ld.close()


def test_switching_between_any_two_controllers_in_contact_is_bumpless():
    ld = make()
    try:
        run_into_contact(ld)
        names = [n for n in CONTROLLER_NAMES if n != "idle"]
        pairs = [(a, b) for a in names for b in names if a != b]
        worst = 0.0
        current = "smc"
        for a, b in pairs:
            if current != a:
                ld.daemon.set_controller(a)
                torques_while(ld, 60)
            ld.daemon.set_controller(b)
            current = b
            taus = torques_while(ld, 60)
            assert ld.daemon.mode == "active", ld.daemon.fault
            worst = max(worst, max_step(taus))
        # Into idle (zero torque) and back, also bumpless.
        ld.daemon.set_controller("smc")
        torques_while(ld, 100)
        ld.daemon.set_controller("idle")
        worst = max(worst, max_step(torques_while(ld, 25)))
        ld.daemon.set_controller("smc")
        worst = max(worst, max_step(torques_while(ld, 50)))
        assert worst < 2.0
    finally:
        ld.close()


def test_kd_step_in_contact_is_ramped_without_a_torque_step():
    ld = make()
    try:
        run_into_contact(ld)
        before = torques_while(ld, 10)
        reply = ld.daemon.set_impedance({"K_d": [2000.0, 2000.0]})
        assert reply["target"]["K_d"] == [[2000.0, 0.0], [0.0, 2000.0]]
        assert reply["effective"]["K_d"][0][0] < 2000.0
        taus = before[-1:] + torques_while(ld, 1000)  # 2 s = 10 time constants
        assert max_step(taus) < 2.0
        eff = ld.daemon.cycle.ramp.effective.K_d
        assert eff[0] == pytest.approx(2000.0, rel=1e-3)
        # first-order: after one time constant about 63 % of the way
        ld2 = make()
        try:
            run_into_contact(ld2)
            ld2.daemon.set_impedance({"K_d": [2000.0, 2000.0]})
            ld2.step(round(0.2 * ld2.daemon.rate_hz))
            k = ld2.daemon.cycle.ramp.effective.K_d[0]
            assert 200.0 + 0.55 * 1800.0 < k < 200.0 + 0.72 * 1800.0
        finally:
            ld2.close()
    finally:
        ld.close()


@pytest.mark.parametrize(
    "request_",
    [
        {"K_d": [float("nan"), 1.0]},
        {"K_d": [-1.0, 10.0]},
        {"M_d": [0.0, 1.0]},
        {"B_d": [1e9, 1.0]},
        {"K_d": [1.0]},
        {"K_d": "stiff"},
        {"K_d": [[1.0, 2.0], [3.0, 4.0]]},
        {"Q_d": [1.0, 1.0]},
        {},
    ],
)
def test_bad_impedance_requests_are_rejected_and_change_nothing(request_):
    ld = make()
    try:
        ld.step(10)
        before = (ld.daemon.cycle.ramp.target, ld.daemon.cycle.ramp.effective)
        with pytest.raises(RequestRejectedError) as e:
            ld.daemon.set_impedance(request_)
        assert str(e.value)
        ld.step(5)
        assert (ld.daemon.cycle.ramp.target, ld.daemon.cycle.ramp.effective) == before
    finally:
        ld.close()


def test_unknown_controller_is_rejected():
    ld = make()
    try:
        ld.step(5)
        for bad in ("turbo", "", None, 3):
            with pytest.raises(RequestRejectedError, match="unknown controller"):
                ld.daemon.set_controller(bad)
        assert ld.daemon.controller_name == "smc"
    finally:
        ld.close()


def test_estop_faults_within_25_cycles_and_requests_mid_fault_are_rejected():
    ld = make()
    try:
        ld.step(200)
        ld.plant.arm.press("estop")
        cycles = 0
        # The pendant's PEN fault may fault the daemon first; the reason names the E-stop once MODE is read.
        while "estop" not in ld.daemon.fault and cycles < 25:
            ld.step()
            cycles += 1
        assert ld.daemon.mode == "fault" and "estop" in ld.daemon.fault, (cycles, ld.daemon.fault)
        assert ld.daemon.cycle.manager.tau == (0.0, 0.0)
        target = ld.daemon.cycle.ramp.target
        with pytest.raises(RequestRejectedError, match="fault"):
            ld.daemon.set_controller("gravity")
        with pytest.raises(RequestRejectedError, match="fault"):
            ld.daemon.set_impedance({"K_d": [300.0, 300.0]})
        assert ld.daemon.controller_name == "smc" and ld.daemon.cycle.ramp.target == target
        events = [e["kind"] for e in ld.daemon.events.get_all(0.0)]
        assert "fault" in events
    finally:
        ld.close()


def test_after_an_estop_release_and_reset_the_arm_comes_back_idle_and_activates():
    """The safety board keeps the E-stop's PEN field ("other") in fault until the next activation: the new
    session after the reset takes that as its baseline, not as a new fault (the dashboard's Reset fault
    then shows idle, and Activate works)."""
    ld = make()
    try:
        ld.step(100)
        ld.plant.arm.press("estop")
        ld.step(40)
        assert ld.daemon.mode == "fault"
        ld.plant.arm.press("release")
        ld.step(5)
        ld.daemon.reset_fault()
        for _ in range(3000):  # the start-up again (the pucks lost power), then idle cycles
            ld.step()
            if ld.daemon.mode == "idle":
                break
        ld.step(100)  # two safety polls (MODE, PEN) at least
        assert ld.daemon.mode == "idle", ld.daemon.fault
        ld.plant.arm.press("activate")
        ld.step(50)
        assert ld.daemon.mode == "active", ld.daemon.fault
    finally:
        ld.close()


def test_lost_replies_hold_then_fault_and_recover_after_reset():
    ld = make()
    try:
        ld.step(200)
        held = ld.daemon.cycle.manager.tau
        ld.plant.arm.drop_probability = 1.0
        ld.step(5)
        assert ld.daemon.mode == "active"
        assert ld.daemon.cycle.manager.tau == held  # last command held
        cycles = 5
        while ld.daemon.mode != "fault" and cycles < 100:
            ld.step()
            cycles += 1
        hold = ld.daemon.cfg.loop.hold_cycles
        assert ld.daemon.mode == "fault"
        assert cycles <= hold + 2
        assert cycles / ld.daemon.rate_hz <= 0.05  # reported within 50 ms
        ld.plant.arm.drop_probability = 0.0
        ld.step(3)
        assert ld.daemon.reset_fault()["mode"] in ("idle", "disconnected")
        with pytest.raises(RequestRejectedError, match="no fault"):
            ld.daemon.reset_fault()
    finally:
        ld.close()


@pytest.mark.slow
def test_energy_tank_never_goes_negative_under_random_operator_changes():
    ld = make(rate=250.0, tank=True, tank_j=(0.02, 0.08))
    try:
        # Random stiffness changes whip the tool past the safety board's 1 m/s now and then; this test is
        # about the tank: the emulated board never velocity-faults here (VL2 = 0, as setVelocityLimit(0)).
        # (It once passed only because the emulator's IFAULT never expired.)
        ld.plant.arm.safety.props[int(SafetyProp.VL2)] = 0
        run_into_contact(ld)
        rng = random.Random(3)
        tank = ld.daemon.cycle.ramp.tank
        assert tank is not None
        lowest = tank.energy_j
        for _ in range(60):  # 60 s, a change every second
            k = rng.uniform(50.0, 4000.0)
            b = rng.uniform(5.0, 200.0)
            ld.daemon.set_impedance({"K_d": [k, rng.uniform(50.0, 4000.0)], "B_d": [b, b]})
            for _ in range(round(ld.daemon.rate_hz)):
                ld.step()
                lowest = min(lowest, tank.energy_j)
            assert ld.daemon.mode == "active", ld.daemon.fault
        assert lowest >= 0.0
        assert tank.refused > 0  # the tank did refuse some increases
    finally:
        ld.close()


def test_status_reports_the_effective_state():
    ld = make()
    try:
        ld.step(10)
        st = ld.daemon.status()
        assert st["mode"] == "active" and st["controller"] == "smc"
        assert st["impedance"]["effective"]["K_d"][0][0] == pytest.approx(200.0)
        assert list(ld.daemon.cfg.safety.torque_limit) == st["limits"]["torque"]
        assert math.isfinite(st["rate_hz"])
    finally:
        ld.close()


def test_an_applied_request_is_published_in_the_next_cycle_not_at_the_next_decimated_sample():
    ld = make()  # 500 Hz loop, 100 Hz telemetry: a sample every 5 cycles
    try:
        run_into_contact(ld)
        d = ld.daemon
        while d.cycles % d._decim != 0:  # just after a decimated sample: the next one is 5 cycles away
            ld.step()
        d.telemetry.get_all(0.0)
        d.set_impedance({"K_d": [900.0, 900.0]})
        ld.step()
        snaps = d.telemetry.get_all(0.0)
        assert len(snaps) == 1
        assert snaps[0].imp_target.K_d[0] == pytest.approx(900.0)
        ld.step(4)  # the cadence is kept: the decimated sample follows as before
        assert len(d.telemetry.get_all(0.0)) == 1
        with pytest.raises(RequestRejectedError):  # a rejected request publishes nothing extra
            d.set_impedance({"K_d": [-1.0, 900.0]})
        ld.step(1)
        assert d.cycles % d._decim != 0
        assert d.telemetry.get_all(0.0) == []
    finally:
        ld.close()


class _StaleTerms:
    """The daemon's observer, whose cached terms claim to be of every pose (a stale cache: never taken,
    because ``cached_terms`` is asked for the exact point and answers None here)."""

    def __init__(self, obs):
        self.inner = obs
        self.stuck = obs.stuck
        self.free_motion = False

    def update(self, *args):
        return self.inner.update(*args)

    def cached_terms(self, model, q, qd):
        return None


def test_the_estimator_reuses_the_observers_terms_and_they_equal_a_fresh_evaluation():
    from wamrt.model.dynamics import compute_all_terms
    from wamrt.model.model import PlanarWamModel
    from wamrt.rt.estimator import Estimator

    ld = make()
    try:
        run_into_contact(ld)
        d = ld.daemon
        obs = d.cycle.estimator.observer
        q = ld.plant.host.read().q_planar  # any measured pose
        est, terms = d.cycle.estimator.update(q, d.cycle.manager.tau, d.dt, (0.0, 0.0), False)
        assert terms is obs.cached_terms(d.model, q, est.qd_hat)  # the HOSM observer's own evaluation
        assert terms == compute_all_terms(d.model, q, est.qd_hat)
        # Not the observer's: another point, another model object.
        assert obs.cached_terms(d.model, (9.0, 9.0), est.qd_hat) is None
        assert obs.cached_terms(PlanarWamModel.from_params(d.model.params), q, est.qd_hat) is None
        # Evaluated afresh when the observer has none.
        est, terms = Estimator(d.model, _StaleTerms(obs)).update(
            q, d.cycle.manager.tau, d.dt, (0.0, 0.0), False
        )
        assert terms == compute_all_terms(d.model, q, est.qd_hat)
    finally:
        ld.close()


def test_reset_of_a_lost_link_does_not_fault_again_before_reinitialising():
    """A reset while the link is still lost (the emulator restarting) leaves the daemon disconnected until
    start-up runs again; the lost-reply count of the cleared fault does not fault it again in the same
    cycle (seen as an intermittent failure of the emulator-restart test)."""
    ld = make()
    try:
        ld.step(200)
        ld.plant.arm.drop_probability = 1.0
        n = 0
        while ld.daemon.mode != "fault" and n < 100:
            ld.step()
            n += 1
        assert ld.daemon.mode == "fault"
        # The count the fault left behind when the last missing cycle was partial, not silent: at the limit.
        ld.daemon.supervisor.incomplete_in_row = ld.daemon.cfg.loop.hold_cycles
        assert ld.daemon.reset_fault()["mode"] == "disconnected"
        ld.step(3)
        assert ld.daemon.mode == "disconnected", ld.daemon.fault
        assert ld.daemon.fault == ""
    finally:
        ld.close()


def test_the_safety_puck_is_polled_every_50_ms_at_any_rate_or_never():
    """The daemon's driver reads MODE (and PEN the cycle after) every ``loop.safety_poll_ms``, whatever the
    rate (what a poll period does on the bus: ``test_safety_poll_adds_two_frames_per_period``)."""
    from wamrt.config import ConfigError, config_from_table
    from wamrt.rt.service import host_config

    for rate, cycles in ((1000.0, 50), (500.0, 25), (50.0, 2)):
        cfg = config_from_table({"loop": {"rate_hz": rate}, "telemetry": {"rate_hz": 50.0}})
        assert host_config(cfg).safety_poll_cycles == cycles
    assert host_config(config_from_table({"loop": {"safety_poll_ms": 0.0}})).safety_poll_cycles == 0
    with pytest.raises(ConfigError, match=r"loop\.safety_poll_ms: must be >= 0"):
        config_from_table({"loop": {"safety_poll_ms": -5.0}})


def test_the_enumeration_wait_is_libbarretts_unless_configured():
    from wamrt.config import ConfigError, config_from_table
    from wamrt.rt.service import host_config

    assert host_config(config_from_table({})).enumerate_wait_s == pytest.approx(0.001)
    assert host_config(
        config_from_table({"bus": {"enumerate_wait_ms": 5}})
    ).enumerate_wait_s == pytest.approx(0.005)
    for bad in (0.0, -1.0, 2000.0):
        with pytest.raises(ConfigError, match=r"bus\.enumerate_wait_ms: must be within"):
            config_from_table({"bus": {"enumerate_wait_ms": bad}})


def test_each_cycle_records_its_compute_time_and_the_parts_of_it():
    ld = make()
    ld.step(200)
    d = ld.daemon
    n = d.rings.recorded
    assert n == 200
    for i in range(n):
        r = d.rings
        read, decide, total = r.read_us[i], r.decide_us[i], r.compute_us[i]
        assert read > 0.0 and decide > 0.0, (i, read, decide)
        # The rest of the compute is the torque frame's clamp and send: never negative.
        assert read + decide <= total + 1e-6, (i, read, decide, total)
    # The parts are per-cycle figures, not copies of one another or of the total.
    assert len({round(d.rings.read_us[i], 3) for i in range(n)}) > 10
