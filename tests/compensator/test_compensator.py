"""Regressor exactness, base-model round trip and the plain-float network export."""

from __future__ import annotations

import time

import numpy as np
import pytest
from network_oracle import torch_predict

from wamrt.compensator.identification import (
    ExcitationSettings,
    base_model,
    base_parameters,
    excitation_reference,
    gaussian_derivatives,
    gaussian_smooth,
    model_torque,
    physical_params,
    regressor,
)
from wamrt.compensator.network import NetworkWeights, NeuralCompensator, train_network
from wamrt.experiment.identify import compensation_summary, plant_model
from wamrt.model import DATASHEET_PARAMS, TRUE_PARAMS, PlanarWamModel


def _samples(n=200, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-2.5, 2.5, (n, 2)), rng.uniform(-2, 2, (n, 2)), rng.uniform(-8, 8, (n, 2))


def test_regressor_reproduces_inverse_dynamics_on_true_parameters():
    for params in (TRUE_PARAMS, DATASHEET_PARAMS, TRUE_PARAMS.with_(rotor1=0.1, rotor2=0.05)):
        m = PlanarWamModel.from_params(params)
        q, qd, qdd = _samples()
        y = regressor(q, qd, qdd) @ base_parameters(m)
        assert np.max(np.abs(y - model_torque(m, q, qd, qdd).reshape(-1))) < 1e-10


def test_base_model_and_physical_params_round_trip():
    m = PlanarWamModel.from_params(TRUE_PARAMS)
    theta = base_parameters(m)
    q, qd, qdd = _samples(seed=1)
    ref = model_torque(m, q, qd, qdd)
    assert np.max(np.abs(model_torque(base_model(theta), q, qd, qdd) - ref)) < 1e-10
    p = physical_params(theta, prior=TRUE_PARAMS)
    assert abs(p.I1 - TRUE_PARAMS.I1) < 1e-9 and abs(p.c2v - TRUE_PARAMS.c2v) < 1e-9
    assert np.max(np.abs(model_torque(PlanarWamModel.from_params(p), q, qd, qdd) - ref)) < 1e-9


@pytest.mark.slow
def test_network_export_evaluates_like_torch(tmp_path):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, 6)) * [1, 1, 0.5, 0.5, 3, 3] + [-1, 2, 0, 0, 0, 0]
    y = np.stack([np.tanh(x[:, 2] * 4) * 0.3 + 0.1 * x[:, 0], 0.2 * np.sin(x[:, 1]) - 0.05 * x[:, 4]], axis=1)
    w = train_network(x, y, epochs=200, seed=0)
    path = tmp_path / "net.json"
    NeuralCompensator(w).to_json(path)
    net = NeuralCompensator.from_json(path)
    assert isinstance(net.weights, NetworkWeights)
    ref = torch_predict(w, x)
    got = np.array([net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5])) for r in x])
    assert np.max(np.abs(got - ref)) < 1e-10
    # the fit learned something
    assert np.mean((ref - y) ** 2) < 0.5 * np.mean((y - y.mean(axis=0)) ** 2)
    n = 2000
    t0 = time.perf_counter()
    for _ in range(n):
        net.predict((0.1, 2.0), (0.3, -0.2), (1.0, 0.5))
    assert (time.perf_counter() - t0) / n < 15e-6


@pytest.mark.slow
def test_training_learns_a_stribeck_residual_and_ignores_masked_samples():
    # The residual the identified model leaves: a Stribeck excess (F_s - F_c) exp(-(qd/v_s)^2) sign(qd),
    # v_s = 0.05 rad/s, on top of noise; masked (stiction) samples carry large unpredictable torques.
    rng = np.random.default_rng(5)
    n = 3000
    q = rng.uniform([-2.0, 1.5], [-0.5, 2.9], (n, 2))
    qd = rng.normal(0.0, 0.4, (n, 2)) * rng.choice([0.15, 1.0], (n, 2))
    qdd = rng.normal(0.0, 2.0, (n, 2))
    x = np.hstack([q, qd, qdd])
    excess = np.array([0.32, 0.41])
    y = excess * np.exp(-((qd / 0.05) ** 2)) * np.sign(qd) + rng.normal(0.0, 0.01, (n, 2))
    mask = np.abs(qd) >= 0.02
    y[~mask] = rng.uniform(-1.3, 1.3, (~mask).sum())
    w = train_network(x, y, epochs=1500, seed=0, mask=mask)
    pred = torch_predict(w, x)
    for i in range(2):
        m = mask[:, i]
        before = np.sqrt(np.mean(y[m, i] ** 2))
        after = np.sqrt(np.mean((y[m, i] - pred[m, i]) ** 2))
        assert after < 0.5 * before, (i, before, after)


@pytest.mark.slow
def test_the_ripple_head_learns_the_motors_ripple_that_the_network_cannot(tmp_path):
    """A residual of torque ripple (6 cycles per motor turn: 108 per J4 turn, 170 per J2 turn through the
    gearing) on top of a smooth term: the paper's network alone leaves most of the ripple; with the ripple
    head (``ripple_orders``) the fit removes it. Exported and evaluated in plain floats, as torch does."""
    rng = np.random.default_rng(7)
    n = 3000
    q = rng.uniform([-2.0, 1.5], [-0.5, 2.9], (n, 2))
    qd = rng.normal(0.0, 0.5, (n, 2))
    qdd = rng.normal(0.0, 2.0, (n, 2))
    x = np.hstack([q, qd, qdd])
    ripple = np.stack([0.06 * np.sin(6 * 28.25 * q[:, 0] + 1.1), 0.14 * np.sin(6 * -18.0 * q[:, 1] + 0.7)], 1)
    y = ripple + 0.05 * np.tanh(qd) + rng.normal(0.0, 0.005, (n, 2))
    plain = train_network(x, y, epochs=800, seed=0)
    with_head = train_network(x, y, epochs=800, seed=0, ripple_orders=(6, 12))
    for i in range(2):
        before = np.sqrt(np.mean(y[:, i] ** 2))
        left_plain = np.sqrt(np.mean((y[:, i] - torch_predict(plain, x)[:, i]) ** 2))
        left_head = np.sqrt(np.mean((y[:, i] - torch_predict(with_head, x)[:, i]) ** 2))
        assert left_plain > 0.6 * before, (i, before, left_plain)
        assert left_head < 0.2 * before, (i, before, left_head)
    path = tmp_path / "ripple.json"
    NeuralCompensator(with_head).to_json(path)
    net = NeuralCompensator.from_json(path)
    assert net.weights.ripple_orders == (6, 12) and len(net.weights.Wr[0]) == 12
    got = np.array([net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5])) for r in x[:200]])
    assert np.max(np.abs(got - torch_predict(with_head, x[:200]))) < 1e-10
    # a head of other motors, or no orders, is refused
    import json

    bad = json.loads(path.read_text())
    bad["ripple"]["motors"] = [4]
    with pytest.raises(ValueError, match=r"ripple\.motors"):
        NetworkWeights.from_dict(bad)
    bad["ripple"] = {"motors": [2, 3, 4], "orders": [], "W": []}
    with pytest.raises(ValueError, match=r"ripple\.orders"):
        NetworkWeights.from_dict(bad)


def test_other_hidden_sizes_export_and_evaluate(tmp_path):
    rng = np.random.default_rng(4)
    x = rng.normal(size=(200, 6))
    y = np.stack([np.tanh(x[:, 2]), 0.1 * x[:, 1]], axis=1)
    w = train_network(x, y, epochs=50, seed=0, hidden=12)
    path = tmp_path / "net12.json"
    NeuralCompensator(w).to_json(path)
    net = NeuralCompensator.from_json(path)
    got = np.array([net.predict((r[0], r[1]), (r[2], r[3]), (r[4], r[5])) for r in x])
    assert np.max(np.abs(got - torch_predict(w, x))) < 1e-10


def test_excitation_reference_stays_inside_limits_and_reverses_quickly():
    st = ExcitationSettings()
    for seed in (1, 2, 3):
        ref = excitation_reference(st, seed)
        t = np.arange(0.0, st.duration, 0.01)
        r = [ref(float(tt)) for tt in t]
        qr = np.array([x[0] for x in r])
        vr = np.array([x[1] for x in r])
        ar = np.array([x[2] for x in r])
        assert qr[:, 0].min() > -2.2 and qr[:, 0].max() < 2.0
        assert qr[:, 1].min() > 0.2095 + 1.0 and qr[:, 1].max() < 3.15
        assert (vr > 0.5).any(axis=0).all() and (vr < -0.5).any(axis=0).all()
        # few slow plateaus: the reference is rarely both slow and barely accelerating (after the fade-in)
        slow = (np.abs(vr) < 0.05) & (np.abs(ar) < 0.3) & (t[:, None] > st.ramp_s)
        assert slow.mean() < 0.03


def test_gaussian_derivatives_are_exact_on_a_quadratic_and_filters_alike():
    h = 0.002
    t = np.arange(0.0, 2.0, h)
    q = np.stack([1.0 + 0.5 * t + 0.75 * t * t, -0.2 * t * t], axis=1)
    qd, qdd = gaussian_derivatives(q, h, sigma=5)
    inner = slice(60, -60)
    assert np.max(np.abs(qd[inner, 0] - (0.5 + 1.5 * t[inner]))) < 1e-6
    assert np.max(np.abs(qdd[inner] - [1.5, -0.4])) < 1e-5
    # the torque smoother is the same kernel: a linear signal passes unchanged in the interior
    tau = np.stack([t, 2.0 * t], axis=1)
    assert np.max(np.abs(gaussian_smooth(tau, 5)[inner] - tau[inner])) < 1e-12


def test_plant_model_carries_the_emulators_joint_friction():
    from sim_backend.world import JointFriction
    from wamrt.model.dynamics import coulomb_bound

    fr = JointFriction()
    m = plant_model()
    for i in range(2):
        assert coulomb_bound(m, i, 0.0) == pytest.approx(fr.static[i])
        assert coulomb_bound(m, i, 1.0) == pytest.approx(fr.coulomb[i], abs=1e-12)
        for v in (0.01, 0.05, 0.2):
            assert coulomb_bound(m, i, v) == pytest.approx(fr.bound(i, v), rel=1e-12)
    assert (m.params.fv1, m.params.fv2) == fr.viscous


def test_compensation_summary_is_per_pairing_on_moving_samples():
    rep = {
        "moving": {
            "datasheet": [0.8, 0.4],
            "identified": [0.02, 0.04],
            "identified_plus_network": [0.01, 0.03],
            "identified_coulomb": [0.05, 0.05],
        },
        "all": {"datasheet": [9.0, 9.0]},
    }
    s = compensation_summary(rep)
    # No network over Eq. (1) in this report: only the shipped pairing is summarised.
    assert set(s) == {"identified"}
    assert s["identified"]["reduction"] == pytest.approx([0.5, 0.25])
    assert s["identified"]["datasheet_ratio"] == pytest.approx([80.0, 0.4 / 0.03])
