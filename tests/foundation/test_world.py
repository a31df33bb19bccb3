"""The emulator really is the plant: contact stiffness and friction as configured, gravity, quantisation."""

from __future__ import annotations

import math
import time

import pytest

from sim_backend.drive_train import RIGID_DRIVE
from sim_backend.drivers import LockstepDriver, RealtimeDriver, world_config
from sim_backend.encoders import planar_counts, quantise
from sim_backend.world import NO_FRICTION, ArmWorld, SurfaceConfig, WorldConfig
from wamrt.config import EmulatorSettings
from wamrt.model import gravity_torque, inverse_kinematics, jacobian
from wamrt.model import linalg2 as la

PERIOD = 0.002


def _cartesian_pd(w: ArmWorld, target, vt=(0.0, 0.0), kp=(3e4, 3e4), kd=(300.0, 300.0)) -> None:
    """A stiff Cartesian PD on ground truth plus exact gravity (a test fixture, not a controller)."""
    t = w.truth()
    j = jacobian(w.model, w.q)
    f = (
        kp[0] * (target[0] - t.x[0]) + kd[0] * (vt[0] - t.xd[0]),
        kp[1] * (target[1] - t.x[1]) + kd[1] * (vt[1] - t.xd[1]),
    )
    w.set_torque(la.add(gravity_torque(w.model, w.q), la.tmatvec(j, f)))
    w.step(PERIOD)


@pytest.mark.parametrize("stiffness", [1000.0, 2000.0, 5000.0])
def test_static_push_gives_the_configured_stiffness(stiffness):
    w = ArmWorld(
        WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION, surface=SurfaceConfig(stiffness=stiffness))
    )
    for depth in (0.005, 0.01, 0.02):
        w.reset(inverse_kinematics(w.model, (0.07, 0.5)))
        for _ in range(1500):
            _cartesian_pd(w, (0.08 + depth, 0.5))
        t = w.truth()
        assert t.penetration > 0.5 * depth * 3e4 / (3e4 + stiffness)
        k = -t.f_contact[0] / t.penetration
        assert k == pytest.approx(stiffness, rel=0.05)
    w.close()


@pytest.mark.parametrize("mu", [0.1, 0.2, 0.4])
def test_sliding_friction_is_mu_times_normal_force(mu):
    w = ArmWorld(WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION, surface=SurfaceConfig(friction=mu)))
    w.reset(inverse_kinematics(w.model, (0.07, 0.45)))
    for _ in range(500):
        _cartesian_pd(w, (0.1, 0.45), kp=(1500.0, 3e4))
    ratios = []
    for i in range(1000):
        v = 0.05 if i < 500 else -0.05
        z = 0.45 + v * (i % 500) * PERIOD if v > 0 else 0.5 + v * (i % 500) * PERIOD
        _cartesian_pd(w, (0.1, z), (0.0, v), kp=(1500.0, 3e4))
        t = w.truth()
        if i % 500 > 100:
            assert t.f_contact[0] < -5.0  # pressing
            assert math.copysign(1.0, t.f_contact[1]) == -math.copysign(1.0, t.xd[1])  # opposes sliding
            ratios.append(abs(t.f_contact[1] / t.f_contact[0]))
    assert sum(ratios) / len(ratios) == pytest.approx(mu, rel=0.05)
    w.close()


@pytest.mark.parametrize("friction", [True, False])
def test_gravity_compensated_arm_stays_and_zero_torque_falls(friction):
    cfg = WorldConfig(drive=RIGID_DRIVE) if friction else WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION)
    w = ArmWorld(cfg)
    q0 = inverse_kinematics(w.model, (-0.3, 0.55))
    w.reset(q0)
    x0 = w.truth().x
    for _ in range(2500):  # 5 s
        w.set_torque(gravity_torque(w.model, w.q))
        w.step(PERIOD)
    assert math.dist(w.truth().x, x0) < 1e-3
    w.reset(q0)
    for _ in range(250):  # 0.5 s
        w.set_torque((0.0, 0.0))
        w.step(PERIOD)
    assert w.truth().x[1] < x0[1] - 0.05  # fell by more than 5 cm
    w.close()


def test_gravity_compensation_with_the_wrong_model_drifts():
    """Only the true gravity holds the frictionless arm: the emulator is the plant, not the nominal model."""
    from wamrt.model import DATASHEET_PARAMS, PlanarWamModel

    w = ArmWorld(WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION))
    wrong = PlanarWamModel.from_params(DATASHEET_PARAMS)
    w.reset(inverse_kinematics(w.model, (-0.3, 0.55)))
    x0 = w.truth().x
    for _ in range(1000):
        w.set_torque(gravity_torque(wrong, w.q))
        w.step(PERIOD)
    assert math.dist(w.truth().x, x0) > 0.01
    w.close()


def test_quantised_angles_step_by_the_protocol_resolutions():
    base = (-0.5, 1.9)
    qa = quantise(base)
    steps1, steps2 = set(), set()
    prev = qa
    for k in range(1, 400):
        q = quantise((base[0] + k * 1e-6, base[1] + k * 1e-6))
        if q[0] != prev[0]:
            steps1.add(round(q[0] - prev[0], 9))
        if q[1] != prev[1]:
            steps2.add(round(q[1] - prev[1], 9))
        prev = q
    assert steps2 and all(s == pytest.approx(8.52e-5, rel=3e-3) for s in steps2)
    assert steps1 and all(s == pytest.approx(2.72e-5, rel=3e-3) for s in steps1)
    assert abs(qa[0] - base[0]) < 1e-4 and abs(qa[1] - base[1]) < 1e-4
    # Without the encoder phase the emulator's counts are the protocol page's home-pose golden vector.
    assert planar_counts((-2.0, 3.13), phase=(0.0, 0.0, 0.0, 0.0)) == (0, -36833, 36832, -36728)


def test_lockstep_is_deterministic_and_advances_one_period():
    def run():
        w = ArmWorld(world_config(EmulatorSettings()))
        w.reset(inverse_kinematics(w.model, (-0.2, 0.5)))
        d = LockstepDriver(w, PERIOD)
        out = []
        for k in range(300):
            m = d.apply((5.0 * math.sin(0.01 * k), 2.0))
            out.append((m.t, m.q))
        w.close()
        return out

    a, b = run(), run()
    assert a == b
    assert a[0][0] == pytest.approx(PERIOD)
    assert a[-1][0] == pytest.approx(300 * PERIOD)


def test_realtime_driver_tracks_the_wall_clock():
    w = ArmWorld(WorldConfig())
    d = RealtimeDriver(w)
    d.start()
    t0 = time.monotonic()
    time.sleep(0.5)
    sim_t = d.measure().t
    wall = time.monotonic() - t0
    d.stop()
    assert sim_t == pytest.approx(wall, abs=0.15)
    w.close()


def test_bad_emulator_settings_are_rejected():
    with pytest.raises(ValueError, match="stiffness"):
        ArmWorld(WorldConfig(surface=SurfaceConfig(stiffness=-1.0)))
    with pytest.raises(ValueError, match="parameter_set"):
        world_config(EmulatorSettings(parameter_set="nope"))
    with pytest.raises(ValueError, match="physics_hz"):
        ArmWorld(WorldConfig(physics_hz=float("nan")))


def test_a_reading_part_way_through_a_step_is_the_joints_at_that_instant():
    w = ArmWorld(WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION))
    w.reset(inverse_kinematics(w.model, (0.07, 0.45)))
    for _ in range(200):
        w.set_torque((0.0, 0.0))  # falling under gravity: the joints move
        w.step(w.dt)
    q, qd = w.q, w.qd
    assert abs(qd[0]) + abs(qd[1]) > 0.1
    w.lead = 0.4 * w.dt
    j = w.joint_positions()
    assert (j[1], j[3]) == pytest.approx((q[0] + qd[0] * w.lead, q[1] + qd[1] * w.lead), abs=1e-12)
    assert w.truth().t == pytest.approx(w.time() + w.lead)
    w.close()


def test_a_torque_arriving_part_way_through_a_step_acts_for_the_rest_of_it():
    """Arriving at lead = 0.25 dt, a torque moves the step's mean torque by 0.75 of its change; the next
    step applies it whole."""

    def next_rate(frac: float, tau: tuple[float, float]) -> tuple[float, float]:
        w = ArmWorld(WorldConfig(drive=RIGID_DRIVE, friction=NO_FRICTION))
        w.reset(inverse_kinematics(w.model, (0.07, 0.45)))
        g = gravity_torque(w.model, w.q)
        w.set_torque(g)
        w.step(w.dt)
        w.lead = frac * w.dt
        w.set_torque(la.add(g, tau))
        w.step(w.dt)
        out = w.qd
        w.close()
        return out

    base = next_rate(0.0, (0.0, 0.0))
    whole = next_rate(0.0, (2.0, -1.0))
    part = next_rate(0.25, (2.0, -1.0))
    for i in range(2):
        assert part[i] - base[i] == pytest.approx(0.75 * (whole[i] - base[i]), rel=0.02)
