"""Levant & Livne's filtering differentiator (backward Euler): gains, implicit solve, exactness on
noise-free signals, noise attenuation against the plain differentiator, and its use in the HOSM observer."""

from __future__ import annotations

import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wamrt.bench.estimation import force_recovery_run
from wamrt.estimation.differentiators import (
    LEVANT_RATIOS,
    FilteringDifferentiator,
    filtering_gains,
    levant_gains,
    nonrecursive_ratios,
    solve_implicit_order,
    step_filtering_implicit,
    step_implicit,
)
from wamrt.estimation.hosm_observer import HosmObserver
from wamrt.estimation.settings import HosmSettings
from wamrt.model import TRUE_PARAMS, PlanarWamModel

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)


def test_nonrecursive_ratios_match_levant() -> None:
    """Order 2 is the observer's (2, 2.12, 1.1); orders 3 and 4 are Levant's published sets."""
    assert nonrecursive_ratios(2) == pytest.approx(LEVANT_RATIOS, rel=1e-3)
    assert nonrecursive_ratios(3) == pytest.approx((3.0, 4.16, 3.06, 1.1), rel=2e-3)
    assert nonrecursive_ratios(4) == pytest.approx((5.0, 10.03, 9.30, 4.57, 1.1), rel=2e-3)
    a = filtering_gains(16.0, 3)
    assert a == pytest.approx((3.0 * 2.0, 4.16 * 4.0, 3.06 * 8.0, 1.1 * 16.0), rel=2e-3)
    with pytest.raises(ValueError):
        filtering_gains(0.0, 3)
    with pytest.raises(ValueError):
        nonrecursive_ratios(8)


@settings(max_examples=300, deadline=None)
@given(
    b=st.floats(-1.0, 1.0),
    h=st.floats(1e-4, 1e-2),
    L=st.floats(1e-2, 1e5),
    m=st.integers(1, 5),
)
def test_implicit_solution_satisfies_the_inclusion(b: float, h: float, L: float, m: int) -> None:
    a = filtering_gains(L, m)
    e, s = solve_implicit_order(b, h, a)
    assert -1.0 <= s <= 1.0
    if e != 0.0:
        assert s == math.copysign(1.0, e)
    lhs = e + h ** (m + 1) * a[m] * s
    for j in range(m):
        lhs += h ** (j + 1) * a[j] * math.copysign(abs(e) ** ((m - j) / (m + 1)), e)
    assert lhs == pytest.approx(b, rel=1e-9, abs=1e-15)


def test_without_filtering_equals_the_implicit_differentiator() -> None:
    """nf = 0 with the order-2 gains is ``step_implicit`` (same equations, same solve)."""
    g = levant_gains(500.0)
    x = [0.1, 0.2, 0.3]
    z = (0.1, 0.2, 0.3)
    h = 0.002
    for k in range(300):
        y = 0.1 + 1e-3 * math.sin(0.1 * k) + 2e-4 * (k % 7)
        step_filtering_implicit(x, y, 0.5, h, g, 0)
        z = step_implicit(*z, y, 0.5, h, *g)[:3]
    assert x == pytest.approx(list(z), rel=1e-10, abs=1e-12)


def _sine_errors(nf: int, h: float, L: float = 2.0, T: float = 8.0) -> tuple[float, float, float]:
    d = FilteringDifferentiator(L, 2, nf)
    d.reset(0.0, 1.0, 0.0)
    e = [0.0, 0.0, 0.0]
    for k in range(1, round(T / h) + 1):
        t = k * h
        z = d.update(math.sin(t), h)
        if t > T / 2:
            e[0] = max(e[0], abs(z[0] - math.sin(t)))
            e[1] = max(e[1], abs(z[1] - math.cos(t)))
            e[2] = max(e[2], abs(z[2] + math.sin(t)))
    return (e[0], e[1], e[2])


@pytest.mark.parametrize("nf", [1, 2])
def test_exact_on_a_noise_free_sine(nf: int) -> None:
    """y = sin t, L = 2 >= |y'''|: after the transient the errors are those of backward Euler, O(h)."""
    e3 = _sine_errors(nf, 1e-3)
    e4 = _sine_errors(nf, 1e-4, T=6.0)
    assert e3[0] < 1e-9 and e3[1] < 6e-4 and e3[2] < 1.2e-3
    assert e4[1] < 6e-5 and e4[2] < 1.2e-4  # first order in h


@pytest.mark.parametrize("nf", [1, 2])
def test_polynomial_converges_from_wrong_start(nf: int) -> None:
    """y = 0.5 + 0.3 t + 1.5 t^2 (y''' = 0) from zero derivative estimates: y' and y'' become exact."""
    d = FilteringDifferentiator(50.0, 2, nf)
    d.reset(0.5)
    h = 2e-3
    z: tuple[float, ...] = ()
    t = 0.0
    for k in range(1, 2001):
        t = k * h
        z = d.update(0.5 + 0.3 * t + 1.5 * t * t, h)
    assert z[0] == pytest.approx(0.5 + 0.3 * t + 1.5 * t * t, abs=1e-9)
    assert z[1] == pytest.approx(0.3 + 3.0 * t, abs=1e-2)  # backward difference: 3 h / 2 = 3e-3
    assert z[2] == pytest.approx(3.0, abs=1e-6)


def _noisy_rms(
    nf: int, h: float, q: float, noise: str, L: float = 2.0, T: float = 10.0
) -> tuple[float, float]:
    rng = random.Random(1)
    d = FilteringDifferentiator(L, 2, nf)
    d.reset(0.0, 1.0, 0.0)
    s1 = s2 = 0.0
    n = 0
    for k in range(1, round(T / h) + 1):
        t = k * h
        y = math.sin(t)
        ym = q * math.floor(y / q + 0.5) if noise == "quantised" else y + rng.uniform(-q, q)
        z = d.update(ym, h)
        if t > T / 2:
            s1 += (z[1] - math.cos(t)) ** 2
            s2 += (z[2] + math.sin(t)) ** 2
            n += 1
    return (math.sqrt(s1 / n), math.sqrt(s2 / n))


@pytest.mark.parametrize(
    ("h", "noise", "max_ratio"),
    [(1e-3, "quantised", 0.7), (1e-4, "quantised", 0.25), (1e-3, "uniform", 0.55), (1e-4, "uniform", 0.3)],
)
def test_filtering_attenuates_noise(h: float, noise: str, max_ratio: float) -> None:
    """sin t measured with a 1e-3 quantiser (or +-1e-3 uniform noise), L = 2: one filtering stage cuts the
    velocity and acceleration RMS errors. The gain grows with the number of samples within the
    differentiator's time scale (eps / L)^(1/3) = 80 ms: 1.6-2x at 1 kHz, 4-6x at 10 kHz."""
    plain = _noisy_rms(0, h, 1e-3, noise)
    filt = _noisy_rms(1, h, 1e-3, noise)
    assert filt[0] < max_ratio * plain[0], (plain, filt)
    assert filt[1] < plain[1], (plain, filt)


def test_differentiator_argument_checks() -> None:
    with pytest.raises(ValueError):
        FilteringDifferentiator(1.0, 0, 1)
    with pytest.raises(ValueError):
        FilteringDifferentiator(1.0, 2, -1)
    d = FilteringDifferentiator(1.0, 3, 1)
    d.reset(1.0, 2.0, 3.0, 4.0)
    assert d.x == [0.0, 1.0, 2.0, 3.0, 4.0]
    d.set_L(16.0)
    assert d.a == filtering_gains(16.0, 4)


@pytest.mark.parametrize("nf", [1, 2])
def test_observer_with_filtering_recovers_the_force(nf: int) -> None:
    """The observer's channel as a filtering differentiator: noise-free force recovery as accurate as the
    plain observer, and the quantised case stays within its bound (10 % of |F|)."""
    f = (8.0, -6.0)
    rows = force_recovery_run(HosmObserver(MODEL, HosmSettings(filtering=nf)), f_ext=f, T=1.0)
    last = rows[-1]
    assert last[2] == pytest.approx(f, abs=0.3)
    assert last[4] == pytest.approx(last[3], abs=1e-3)
    rows = force_recovery_run(
        HosmObserver(MODEL, HosmSettings(filtering=nf)), f_ext=f, T=1.2, quantised=True, f_on=0.1
    )
    errs = [math.hypot(r[2][0] - r[1][0], r[2][1] - r[1][1]) for r in rows if r[0] > 0.6]
    assert math.sqrt(sum(e * e for e in errs) / len(errs)) < 1.0


def test_observer_filtering_settings_validated() -> None:
    """Refused when the settings are built (a ``__post_init__``), before any observer."""
    from wamrt.estimation.settings import AdaptationSettings

    for bad in (
        {"filtering": 4},
        {"filtering": -1},
        {"filtering": 1, "discretisation": "homogeneous"},
        {"filtering": 1, "k1": (1.0, 0.0)},
        {"filtering": 1, "adaptation": AdaptationSettings(law="paper")},
    ):
        with pytest.raises(ValueError, match="filtering"):
            HosmSettings(**bad)
