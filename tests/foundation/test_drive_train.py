"""The WAM-like drive train behaves as its settings say: the encoders read the motor side of a cable that
stretches under load and rings at its resonance, the torque constants are off per motor, the motors ripple
with their angle, friction grows with the load, and gravity has the arm's own first moments; the ideal
plant is what the world was without them."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_backend.drive_train import RIGID_DRIVE, DriveTrain, applied_torque, ripple_torque
from sim_backend.drivers import LockstepDriver, world_config
from sim_backend.world import ArmWorld, JointFriction, SurfaceConfig, WorldConfig
from wamrt.config import IDEAL_PLANT, ConfigError, EmulatorSettings
from wamrt.model import gravity_torque
from wamrt.model.model import PlanarWamModel

Q = (-1.0, 1.2)
"""A pose away from the stops, rad."""


def _world(drive: DriveTrain, **kw) -> ArmWorld:
    w = ArmWorld(WorldConfig(drive=drive, surface=SurfaceConfig(enabled=False), **kw))
    w.reset(Q)
    return w


def _hold(w: ArmWorld, tau, steps: int) -> None:
    for _ in range(steps):
        w.set_torque(tau)
        w.substep()


def test_the_cable_stretches_by_the_load_over_its_stiffness_and_the_encoders_read_the_motor_side():
    drive = DriveTrain(kt_error=(0.0, 0.0, 0.0, 0.0), cogging_nm=0.0, load_friction=0.0)
    w = _world(drive)
    g = gravity_torque(w.model, Q)
    # Hold the link at Q: gravity through the cable, then let the ringing die out (the link is held by its
    # dry friction while the motor settles on the stretched cable).
    _hold(w, g, 3000)
    stretch = (w.q_motor[0] - w.q[0], w.q_motor[1] - w.q[1])
    k = drive.cable_stiffness
    assert stretch[0] == pytest.approx(g[0] / k[0], rel=0.05)
    assert stretch[1] == pytest.approx(g[1] / k[1], rel=0.05)
    assert abs(stretch[0]) > 5e-4  # J2 holds about 10 N m: more than a milliradian, many encoder counts
    # The pucks' encoders read the motor side, the joint encoders the links.
    assert w.joint_positions()[1] == pytest.approx(w.q_motor[0], abs=1e-12)
    assert w.link_positions()[1] == pytest.approx(w.q[0], abs=1e-12)
    d = LockstepDriver(w, 0.002)
    assert d.measure().q[0] == pytest.approx(w.q_motor[0], abs=5e-5)
    w.close()


def test_the_motor_rings_at_the_cable_resonance():
    """With the link held by a large dry friction, a torque step rings the rotor at sqrt(k / J_rotor)."""
    drive = DriveTrain(
        kt_error=(0.0, 0.0, 0.0, 0.0), cogging_nm=0.0, load_friction=0.0, cable_damping=(0.5, 0.1)
    )
    w = ArmWorld(
        WorldConfig(
            drive=drive,
            friction=JointFriction(coulomb=(200.0, 200.0), static=(200.0, 200.0), viscous=(0.0, 0.0)),
        )
    )
    w.reset(Q)
    g = gravity_torque(w.model, Q)
    tau = (g[0] + 5.0, g[1] + 1.0)
    th = []
    for _ in range(1000):
        w.set_torque(tau)
        w.substep()
        th.append(w.q_motor[1] - w.q[1])
    x = np.asarray(th) - np.mean(th[500:])
    crossings = np.nonzero(np.diff(np.sign(x)))[0]
    f = (len(crossings) - 1) / 2.0 / ((crossings[-1] - crossings[0]) * w.dt)
    expected = math.sqrt(drive.cable_stiffness[1] / drive.rotor_inertia[1]) / (2 * math.pi)
    assert f == pytest.approx(expected, rel=0.05)
    w.close()


def test_torque_constant_errors_scale_what_the_motors_produce():
    d = DriveTrain(kt_error=(0.0, -0.05, -0.01, -0.039))
    j2, j4 = applied_torque(d, (10.0, 2.0))
    # J2 is driven by motors 2 and 3 through the differential in equal halves; J4 by motor 4 alone.
    assert j2 == pytest.approx(10.0 * (1.0 + (-0.05 - 0.01) / 2.0), rel=1e-9)
    assert j4 == pytest.approx(2.0 * 0.961, rel=1e-9)
    assert applied_torque(RIGID_DRIVE, (10.0, 2.0)) == (10.0, 2.0)


def test_ripple_is_periodic_in_the_motor_angle():
    d = DriveTrain(cogging_nm=0.01)
    period_j4 = 2.0 * math.pi / (6 * 18.0)  # motor 4 turns 18 times per J4 turn, 6 ripple cycles per turn
    a = ripple_torque(d, (0.3, 0.7))
    b = ripple_torque(d, (0.3, 0.7 + period_j4))
    c = ripple_torque(d, (0.3, 0.7 + period_j4 / 2.0))
    assert a[1] == pytest.approx(b[1], abs=1e-9)
    assert c[1] == pytest.approx(-a[1], abs=1e-9)
    assert max(abs(ripple_torque(d, (0.3, x))[1]) for x in np.linspace(0, period_j4, 50)) == pytest.approx(
        0.01 * 18.0, rel=0.01
    )
    assert ripple_torque(RIGID_DRIVE, (0.3, 0.7)) == (0.0, 0.0)


def test_dry_friction_grows_with_the_transmitted_load():
    """Just below the unloaded breakaway torque the arm stays; with load-dependent friction it stays at a
    larger push too, by about load_friction x the transmitted torque."""
    base = DriveTrain(cable=False, kt_error=(0.0,) * 4, cogging_nm=0.0, load_friction=0.0)
    loaded = DriveTrain(cable=False, kt_error=(0.0,) * 4, cogging_nm=0.0, load_friction=0.04)

    def moved(drive: DriveTrain, push: float) -> float:
        w = _world(drive)
        g = gravity_torque(w.model, Q)
        _hold(w, (g[0] + push, g[1]), 200)
        out = abs(w.q[0] - Q[0])
        w.close()
        return out

    static = WorldConfig().friction.static[0]
    extra = 0.04 * abs(gravity_torque(PlanarWamModel.from_params(WorldConfig().params), Q)[0])
    assert moved(base, static + 0.5 * extra) > 1e-3
    assert moved(loaded, static + 0.5 * extra) < 1e-4


def test_the_arms_own_first_moments_change_its_gravity():
    w = ArmWorld(
        world_config(EmulatorSettings(surface=False, **{**IDEAL_PLANT, "forearm_moment_scale": 1.16}))
    )
    p, nominal = w.config.plant_params, w.config.params
    r = math.hypot(p.c2u, p.c2v) * p.m2
    assert r == pytest.approx(1.16 * math.hypot(nominal.c2u, nominal.c2v) * nominal.m2, rel=1e-9)
    w.close()
    default = world_config(EmulatorSettings())
    assert default.errors.forearm_moment_scale == 1.16 and default.errors.forearm_moment_rotation_deg == 8.0
    assert default.drive == DriveTrain()


def test_the_ideal_plant_is_the_rigid_world():
    cfg = world_config(EmulatorSettings(**IDEAL_PLANT))
    assert cfg.drive.rigid and cfg.errors.nominal


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("cable_stiffness", (0.0, 2200.0)),
        ("rotor_inertia", (math.nan, 0.035)),
        ("cable_damping", (-1.0, 1.0)),
        ("kt_error", (0.0, -1.0, 0.0, 0.0)),
        ("cogging_nm", -0.1),
        ("load_friction", math.inf),
        ("forearm_moment_scale", 0.0),
    ],
)
def test_bad_drive_settings_are_refused_naming_the_key(key, value):
    with pytest.raises(ConfigError, match=key):
        EmulatorSettings(**{key: value})
