"""Levant's second-order differentiator: accuracy, order, implicit solve and chattering."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wamrt.bench.estimation import implicit_vs_explicit, velocity_error_slope
from wamrt.estimation.differentiators import (
    LevantDifferentiator,
    levant_gains,
    solve_implicit,
    step_implicit,
)


def _run(scheme: str, y, dy, ddy, h: float, L: float, T: float, t_skip: float) -> tuple[float, float, float]:
    d = LevantDifferentiator(L, scheme)  # type: ignore[arg-type]
    d.reset(y(0.0), dy(0.0), ddy(0.0))
    e = [0.0, 0.0, 0.0]
    for k in range(1, round(T / h) + 1):
        t = k * h
        z = d.update(y(t), h)
        if t > t_skip:
            e[0] = max(e[0], abs(z[0] - y(t)))
            e[1] = max(e[1], abs(z[1] - dy(t)))
            e[2] = max(e[2], abs(z[2] - ddy(t)))
    return (e[0], e[1], e[2])


def test_levant_gains_scaling() -> None:
    g = levant_gains(8.0)
    assert g == pytest.approx((4.0, 2.12 * 4.0, 8.8))
    with pytest.raises(ValueError):
        levant_gains(0.0)


def test_unknown_scheme_rejected() -> None:
    with pytest.raises(ValueError, match="unknown scheme"):
        LevantDifferentiator(1.0, "rk4")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("scheme", "tol1", "tol2"),
    [("explicit", 1.5e-3, 2.5e-2), ("homogeneous", 3e-5, 2.5e-2), ("implicit", 1.5e-3, 5e-3)],
)
def test_sine_accuracy(scheme: str, tol1: float, tol2: float) -> None:
    """y = sin t at 1 kHz, L = 2 (true |y'''| <= 1): all three outputs track after a transient."""
    e = _run(scheme, math.sin, math.cos, lambda t: -math.sin(t), 1e-3, 2.0, 8.0, 4.0)
    assert e[0] < 1e-6
    assert e[1] < tol1
    assert e[2] < tol2


@pytest.mark.parametrize("scheme", ["explicit", "homogeneous", "implicit"])
def test_polynomial_converges_from_wrong_start(scheme: str) -> None:
    """y = 0.5 + 0.3 t + 1.5 t^2 (y''' = 0), started with zero derivative estimates: y'' -> 3."""
    d = LevantDifferentiator(50.0, scheme)  # type: ignore[arg-type]
    d.reset(0.5)
    h = 2e-3
    z = (0.0, 0.0, 0.0)
    t = 0.0
    for k in range(1, 2001):
        t = k * h
        z = d.update(0.5 + 0.3 * t + 1.5 * t * t, h)
    assert z[1] == pytest.approx(0.3 + 3.0 * t, abs=2e-2)
    assert z[2] == pytest.approx(3.0, abs=0.2)


def test_homogeneous_is_second_order_in_velocity() -> None:
    slope, errs = velocity_error_slope("homogeneous")
    assert slope >= 1.8, (slope, errs)


def test_explicit_is_first_order_in_velocity() -> None:
    """The contrast: forward Euler loses an order for the velocity (so the slope test can fail)."""
    slope, errs = velocity_error_slope("explicit")
    assert 0.8 <= slope <= 1.3, (slope, errs)


def test_implicit_does_not_chatter_with_overestimated_gains() -> None:
    """1 kHz, gains for 100x the true L: the implicit output steps are >= 50x smaller."""
    r = implicit_vs_explicit(rate_hz=1000.0, overestimate=100.0, T=4.0)
    assert r["step_ratio_f2"] >= 50.0, r
    assert r["step_ratio_velocity_error"] >= 50.0, r
    # and the implicit estimate is not worse than the explicit one
    assert r["implicit_max_velocity_error"] <= r["explicit_max_velocity_error"]


@settings(max_examples=300, deadline=None)
@given(
    b=st.floats(-1.0, 1.0),
    h=st.floats(1e-4, 1e-2),
    L=st.floats(1e-2, 1e5),
    c1=st.floats(0.0, 50.0),
    c2=st.floats(0.0, 50.0),
)
def test_implicit_solution_satisfies_the_inclusion(
    b: float, h: float, L: float, c1: float, c2: float
) -> None:
    g0, g1, g2 = levant_gains(L)
    e, s = solve_implicit(b, h, g0, g1, g2, c1, c2)
    assert -1.0 <= s <= 1.0
    if e != 0.0:
        assert s == math.copysign(1.0, e)
    r = math.cbrt(e)
    s1 = g0 * math.copysign(r * r, e) + c2 * e
    lhs = e + h * s1 + h * h * (g1 * r + c1 * s1) + h**3 * g2 * s
    assert lhs == pytest.approx(b, rel=1e-9, abs=1e-15)


def test_implicit_dead_zone_lands_on_sample() -> None:
    """Inside the dead zone |b| <= h^3 g2, z0 equals the sample exactly."""
    g0, g1, g2 = levant_gains(1e4)
    h = 1e-3
    z0, z1, z2 = 1.0, 0.2, 0.0
    y = 1.0 + 0.2 * h + 0.5 * h**3 * g2  # b = 0.5 h^3 g2
    n0, _, _, e, _ = step_implicit(z0, z1, z2, y, 0.0, h, g0, g1, g2)
    assert e == 0.0
    assert n0 == pytest.approx(y, abs=1e-15)


def test_known_input_is_not_attributed_to_the_disturbance() -> None:
    """With u = y'' supplied as a known input, z2 (the unknown part) stays near 0."""
    d = LevantDifferentiator(5.0, "homogeneous")
    d.reset(0.0, 1.0, 0.0)
    h = 1e-3
    z2 = 1.0
    for k in range(1, 6001):
        t = k * h
        _, _, z2 = d.update(math.sin(t), h, u=-math.sin(t - 0.5 * h))
    assert abs(z2) < 1.2e-2  # chattering amplitude h g2 = 5.5e-3
