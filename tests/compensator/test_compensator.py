"""Regressor exactness, base-model round trip and the plain-float network export."""

from __future__ import annotations

import time

import numpy as np

from wamrt.compensator.identification import (
    base_model,
    base_parameters,
    model_torque,
    physical_params,
    regressor,
)
from wamrt.compensator.network import NetworkWeights, NeuralCompensator, torch_predict, train_network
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
