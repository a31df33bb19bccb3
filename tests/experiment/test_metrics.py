"""Metrics on synthetic traces with analytic answers."""

from __future__ import annotations

import numpy as np

from wamrt.control.impedance import ImpedanceParams
from wamrt.experiment.metrics import impedance_error_terms, impedance_errors

IMP = ImpedanceParams((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))


def _trace(n: int = 200, dt: float = 0.002) -> dict[str, np.ndarray]:
    t = np.arange(n) * dt
    a: dict[str, np.ndarray] = {"t": t}
    for i in (1, 2):
        a[f"x_{i}"] = 0.01 * i * t * t  # xd = 0.02 i t, xdd = 0.02 i
        a[f"xd_{i}"] = 0.02 * i * t
        a[f"xm_{i}"] = a[f"x_{i}"] + 1e-3  # a constant offset of the measured FK
        a[f"xhat_d_{i}"] = a[f"xd_{i}"]
        a[f"f_{i}"] = np.full(n, 0.5 * i)
        a[f"f_hat_{i}"] = a[f"f_{i}"]
        for k in ("ref_x", "ref_xd", "ref_xdd"):
            a[f"{k}_{i}"] = np.zeros(n)
    return a


def test_terms_sum_to_ground_truth_impedance_error() -> None:
    a = _trace()
    ie, _ = impedance_errors(a, IMP, 0.002)
    terms = impedance_error_terms(a, IMP, 0.002)
    np.testing.assert_allclose(sum(terms.values()), ie, atol=1e-12)
    # inertia term: M_d xdd = 2 * 0.02 i (exact for a quadratic, central differences inside)
    np.testing.assert_allclose(terms["inertia"][1:-1], np.array([[0.04, 0.08]] * 198), rtol=1e-9)
    np.testing.assert_allclose(terms["force"], -np.array([[0.5, 1.0]] * 200))


def test_estimate_based_error_uses_measured_position() -> None:
    a = _trace()
    ie, ie_est = impedance_errors(a, IMP, 0.002)
    # identical velocity and force estimates: the only difference is K_d times the FK offset, 200 * 1e-3
    np.testing.assert_allclose(ie_est - ie, 0.2, atol=1e-9)
    del a["xm_1"], a["xm_2"]
    ie2, ie_est2 = impedance_errors(a, IMP, 0.002)
    np.testing.assert_allclose(ie_est2, ie2, atol=1e-12)
