"""Model errors are plant settings: scaled masses, inertias and friction and a tool payload change the
emulated arm as configured, bad values are configuration errors naming the key, and the controllers never
see them."""

from __future__ import annotations

import math

import pytest

from sim_backend.drivers import world_config
from sim_backend.world import ArmWorld
from wamrt.config import IDEAL_PLANT, ConfigError, EmulatorSettings, Scenario, scenario_from_table
from wamrt.experiment.runner import load_trace, run_experiment
from wamrt.model import TRUE_PARAMS, PlanarWamModel, gravity_torque, jacobian, mass_matrix
from wamrt.model import linalg2 as la

Q = (-1.0, 1.2)
"""A pose away from the stops, rad."""


def _world(**errors) -> ArmWorld:
    return ArmWorld(world_config(EmulatorSettings(surface=False, **{**IDEAL_PLANT, **errors})))


def _rate_after_one_step(w: ArmWorld, tau) -> tuple[float, float]:
    """Joint rates (rad/s) one physics step after a start from rest at Q under tau (N m)."""
    w.reset(Q)
    w.set_torque(tau)
    w.substep()
    return w.qd


TRUE = PlanarWamModel.from_params(TRUE_PARAMS)


@pytest.mark.parametrize("scale", [0.7, 1.3])
def test_mass_scale_scales_the_gravity_torque_at_rest(scale):
    w = _world(mass_scale=scale, friction_scale=0.0)
    g = gravity_torque(TRUE, Q)
    held = _rate_after_one_step(w, la.scale(scale, g))
    assert max(abs(v) for v in held) < 1e-6  # scale x G holds the arm
    fell = _rate_after_one_step(w, g)
    assert max(abs(v) for v in fell) > 1e-3  # the unscaled G no longer does
    w.close()


def test_payload_adds_its_weight_at_the_tool():
    m = 2.0
    w = _world(payload_kg=m, friction_scale=0.0)
    g = gravity_torque(TRUE, Q)
    j = jacobian(TRUE, Q)
    extra = la.tmatvec(j, (0.0, m * TRUE_PARAMS.gravity))  # J^T of the payload's weight, N m
    # Shoulder at the origin: the payload's torque about q1 is m g times the tool's horizontal lever.
    w.reset(Q)
    lever = w.truth().x[0]
    assert abs(extra[0]) == pytest.approx(m * TRUE_PARAMS.gravity * abs(lever), rel=1e-9)
    held = _rate_after_one_step(w, la.add(g, extra))
    assert max(abs(v) for v in held) < 1e-6
    assert max(abs(v) for v in _rate_after_one_step(w, g)) > 1e-3
    w.close()


def test_inertia_scale_scales_the_link_inertias():
    k = 1.3
    w = _world(inertia_scale=k, friction_scale=0.0)
    model = PlanarWamModel.from_params(TRUE_PARAMS.with_(I1=TRUE_PARAMS.I1 * k, I2=TRUE_PARAMS.I2 * k))
    push = (2.0, 0.5)
    qd = _rate_after_one_step(w, la.add(gravity_torque(TRUE, Q), push))
    expect = la.scale(w.dt, la.solve(mass_matrix(model, Q), push))
    unscaled = la.scale(w.dt, la.solve(mass_matrix(TRUE, Q), push))
    for i in range(2):
        assert qd[i] == pytest.approx(expect[i], rel=0.02)
        assert abs(qd[i] - unscaled[i]) > 0.02 * abs(unscaled[i])
    w.close()


def test_friction_scale_scales_the_joint_friction():
    w1, w2 = _world(), _world(friction_scale=2.0)
    assert w2.friction.coulomb == pytest.approx(la.scale(2.0, w1.friction.coulomb))
    assert w2.friction.static == pytest.approx(la.scale(2.0, w1.friction.static))
    assert w2.friction.viscous == pytest.approx(la.scale(2.0, w1.friction.viscous))
    assert w2.friction.stribeck_velocity == w1.friction.stribeck_velocity
    # 1.5 x the static friction beyond gravity on q2 breaks the joint free, unless friction is doubled.
    push = (0.0, 1.5 * w1.friction.static[1])
    tau = la.add(gravity_torque(TRUE, Q), push)
    for w, moves in ((w1, True), (w2, False)):
        w.reset(Q)
        w.set_torque(tau)
        for _ in range(20):
            w.substep()
        assert (abs(w.qd[1]) > 1e-3) is moves
        w.close()


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("mass_scale", -1.0, "emulator.mass_scale: must be a finite number > 0"),
        ("mass_scale", 0.0, "emulator.mass_scale"),
        ("inertia_scale", -0.5, "emulator.inertia_scale"),
        ("friction_scale", -0.1, "emulator.friction_scale: must be a finite number >= 0"),
        ("payload_kg", -2.0, "emulator.payload_kg"),
        ("mass_scale", float("nan"), "emulator.mass_scale"),
        ("payload_kg", float("inf"), "emulator.payload_kg"),
        ("mass_scale", "heavy", "emulator.mass_scale"),
        ("mass_scal", 1.0, "emulator.mass_scal"),
    ],
)
def test_bad_model_error_settings_are_config_errors_naming_the_key(key, value, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(".", r"\.")):
        scenario_from_table({"emulator": {key: value}})


def test_model_error_settings_refused_when_built_directly():
    with pytest.raises(ConfigError, match=r"emulator\.payload_kg"):
        EmulatorSettings(payload_kg=math.nan)
    assert EmulatorSettings(friction_scale=0.0).friction_scale == 0.0  # a frictionless plant is allowed


def test_the_controller_sees_the_measurements_not_the_plant(tmp_path):
    """The first cycle's torque depends only on the measured start pose and the nominal model, so it is the
    same for a 1.3 x heavier plant; later cycles differ because the plant responds differently."""
    taus = []
    for scale in (1.0, 1.3):
        sc = Scenario(emulator=EmulatorSettings(mass_scale=scale, payload_kg=0.5 * (scale - 1.0)))
        m = run_experiment(
            sc, "smc", "hosm", 0.1, tmp_path / str(scale), nominal="datasheet", compensator=None, plots=False
        )
        assert m["nominal_model"] == "datasheet"
        cols, _ = load_trace(tmp_path / str(scale) / "trace.npz")
        taus.append((cols["tau_1"], cols["tau_2"]))
    (a1, a2), (b1, b2) = taus
    assert (a1[0], a2[0]) == (b1[0], b2[0])
    assert max(abs(x - y) for x, y in zip(a1, b1, strict=True)) > 1e-3
