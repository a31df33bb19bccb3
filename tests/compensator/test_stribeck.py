"""Stribeck-aware friction: the model's curve, the extended regressor, and the identification recovering a
known friction curve (analytic cases, no emulator)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wamrt.compensator.identification import (
    ExcitationData,
    StribeckFit,
    base_model,
    base_parameters,
    gaussian_smooth,
    model_torque,
    physical_params,
    predict_torque,
    stribeck_least_squares,
    stribeck_regressor,
)
from wamrt.model import TRUE_PARAMS, PlanarWamModel
from wamrt.model.dynamics import compute_all_terms, coulomb_bound, friction_torque

# A known friction curve (the scale of the real WAM, not the emulator's values).
KNOWN = TRUE_PARAMS.with_(fc1=0.6, fs1=1.0, vs1=0.04, fv1=2.0, fc2=0.9, fs2=1.2, vs2=0.08, fv2=0.4)


def test_stribeck_curve_of_the_model():
    m = PlanarWamModel.from_params(KNOWN)
    assert m.stribeck
    assert abs(coulomb_bound(m, 0, 0.0) - 1.0) < 1e-12
    assert abs(coulomb_bound(m, 0, 0.04) - (0.6 + 0.4 / math.e)) < 1e-12
    assert abs(coulomb_bound(m, 1, 10.0) - 0.9) < 1e-12
    f = friction_torque(m, (-0.04, 0.08))
    assert abs(f[0] - (-(0.6 + 0.4 / math.e) - 0.08)) < 1e-12
    assert abs(f[1] - (0.9 + 0.3 / math.e + 0.032)) < 1e-12
    assert compute_all_terms(m, (0.3, 1.2), (-0.04, 0.08)).F == f
    # Without F_s (or with F_s <= F_c) the model is Coulomb + viscous, as before.
    plain = PlanarWamModel.from_params(TRUE_PARAMS)
    assert not plain.stribeck and coulomb_bound(plain, 1, 0.0) == TRUE_PARAMS.fc2
    assert not PlanarWamModel.from_params(TRUE_PARAMS.with_(fs1=0.5, vs1=0.05)).stribeck


def _trajectory(n=20000, h=0.002, seed=0):
    """Sums of sines per joint with many slow velocity reversals (q, qd, qdd exact)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * h
    q = np.zeros((n, 2))
    qd = np.zeros((n, 2))
    qdd = np.zeros((n, 2))
    centre = (-1.2, 2.2)
    for i in range(2):
        q[:, i] = centre[i]
        for amp, f in ((0.5, 0.13 + 0.05 * i), (0.15, 0.37 + 0.07 * i), (0.05, 0.91 + 0.1 * i)):
            w, ph = 2 * math.pi * f, rng.uniform(0, 2 * math.pi)
            q[:, i] += amp * np.sin(w * t + ph)
            qd[:, i] += amp * w * np.cos(w * t + ph)
            qdd[:, i] -= amp * w * w * np.sin(w * t + ph)
    return t, q, qd, qdd


def test_extended_regressor_reproduces_the_stribeck_model():
    _, q, qd, qdd = _trajectory(2000)
    m = PlanarWamModel.from_params(KNOWN)
    theta = base_parameters(m)
    Y = stribeck_regressor(q, qd, qdd, (KNOWN.vs1, KNOWN.vs2))
    full = np.concatenate([theta, [KNOWN.fs1 - KNOWN.fc1, KNOWN.fs2 - KNOWN.fc2]])
    assert np.max(np.abs(Y @ full - model_torque(m, q, qd, qdd).reshape(-1))) < 1e-10
    fit = StribeckFit((0.4, 0.3), (0.04, 0.08))
    bm = base_model(theta, stribeck=fit)
    assert np.max(np.abs(model_torque(bm, q, qd, qdd) - model_torque(m, q, qd, qdd))) < 1e-10
    p = physical_params(theta, prior=TRUE_PARAMS, stribeck=fit)
    assert abs(p.fs1 - 1.0) < 1e-12 and abs(p.vs2 - 0.08) < 1e-12


@pytest.mark.slow
def test_identification_recovers_a_known_stribeck_curve():
    _, q, qd, qdd = _trajectory()
    m = PlanarWamModel.from_params(KNOWN)
    tau = model_torque(m, q, qd, qdd)
    theta, fit, cond = stribeck_least_squares(q, qd, qdd, tau)
    t = dict(zip(("fv1", "fc1", "fv2", "fc2"), theta[8:12], strict=True))
    assert abs(t["fc1"] - 0.6) < 1e-3 and abs(t["fc2"] - 0.9) < 1e-3
    assert abs(t["fv1"] - 2.0) < 1e-3 and abs(t["fv2"] - 0.4) < 1e-3
    assert abs(fit.excess[0] - 0.4) < 2e-3 and abs(fit.excess[1] - 0.3) < 2e-3
    assert abs(fit.vs[0] - 0.04) < 4e-4 and abs(fit.vs[1] - 0.08) < 8e-4
    assert np.max(np.abs(theta - base_parameters(m))) < 1e-3
    assert math.isfinite(cond)


@pytest.mark.slow
def test_identification_reports_no_stribeck_term_for_coulomb_friction():
    _, q, qd, qdd = _trajectory(10000)
    m = PlanarWamModel.from_params(TRUE_PARAMS)
    theta, fit, _ = stribeck_least_squares(q, qd, qdd, model_torque(m, q, qd, qdd))
    # A zero excess fits exactly; whatever the search picks for v_s, the fitted excess is ~0 and the model
    # reproduces the Coulomb + viscous torque.
    assert max(fit.excess) < 1e-6
    assert np.max(np.abs(theta - base_parameters(m))) < 1e-6


@pytest.mark.slow
def test_parallel_filtering_recovers_the_curve_from_smoothed_torque():
    """The torque is low-pass filtered (as the excitation's is); the dry-friction columns evaluated at the
    unfiltered rate and filtered alike recover the curve, and ``predict_torque`` reproduces the filtered
    torque; evaluated at the smoothed rate instead, the peak comes out lower and wider."""
    h, sigma = 0.002, 5
    t, q, qd, qdd = _trajectory(30000, h)
    m = PlanarWamModel.from_params(KNOWN)
    rigid = model_torque(m, q, qd, qdd, friction=False) + qd * [KNOWN.fv1, KNOWN.fv2]
    dry = model_torque(m, q, qd, qdd) - rigid
    tau = rigid + gaussian_smooth(dry, sigma)  # rigid part: smooth on this time scale, left as is
    qd_s = gaussian_smooth(qd, sigma)
    theta, fit, _ = stribeck_least_squares(q, qd, qdd, tau, qd_dry=qd, smoothing=sigma)
    assert abs(fit.vs[0] - 0.04) < 2e-3 and abs(fit.vs[1] - 0.08) < 3e-3
    assert abs(fit.excess[0] - 0.4) < 0.02 and abs(fit.excess[1] - 0.3) < 0.02
    _, naive, _ = stribeck_least_squares(q, qd_s, qdd, tau)
    assert naive.vs[0] > 1.1 * 0.04 or naive.excess[0] < 0.9 * 0.4
    data = ExcitationData(t, q, qd, qdd, tau, qd, tau, qd, sigma)
    pred = predict_torque(base_model(theta, stribeck=fit), data)
    assert np.sqrt(np.mean((pred - tau) ** 2)) < 0.01
