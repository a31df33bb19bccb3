"""Adaptation laws: the paper's raw laws, the bounded law (dead zone, leakage, projection, ratios)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wamrt.bench.estimation import TRAJ_PERIOD, adaptation_run
from wamrt.estimation.adaptation import (
    BoundedAdaptation,
    ConstantGains,
    PaperAdaptation,
    make_adapter,
)
from wamrt.estimation.differentiators import LEVANT_RATIOS, levant_gains
from wamrt.estimation.settings import AdaptationSettings

errors = st.lists(st.tuples(st.floats(-1.0, 1.0), st.floats(-10.0, 10.0)), min_size=1, max_size=200)


@settings(max_examples=100, deadline=None)
@given(errors)
def test_paper_laws_lam2_lam1_never_decrease(seq: list[tuple[float, float]]) -> None:
    a = PaperAdaptation(100.0)
    lam2, lam1 = a.lam2, a.lam1
    for e, s1 in seq:
        a.update(e, s1, 1e-3)
        assert a.lam2 >= lam2 and a.lam1 >= lam1
        lam2, lam1 = a.lam2, a.lam1


def test_paper_law_lam0_can_decrease_and_maps_to_levant_gains() -> None:
    a = PaperAdaptation(100.0)
    assert a.gains() == pytest.approx(levant_gains(100.0), rel=1e-12)
    for _ in range(100):
        a.update(0.0, 1.0, 1e-2)  # integral of sign grows positive
    before = a.lam0
    a.update(0.0, -5.0, 1e-2)  # s1 < 0 with a positive integral: lam0' < 0
    assert a.lam0 < before
    # the exact rates of Eqs. (12)-(14) for one step
    b = PaperAdaptation(8.0)
    l2, l1, l0 = b.lam2, b.lam1, b.lam0
    b.update(0.008, 0.25, 0.1)
    assert b.lam2 == pytest.approx(l2 + 0.1 * 0.008 ** (5 / 3))
    assert b.lam1 == pytest.approx(l1 + 0.1 * 0.25**1.5)
    assert b.lam0 == pytest.approx(l0 + 0.1 * 0.25 * 0.1)


def test_paper_nonnegative_option_clips_lam0() -> None:
    a = PaperAdaptation(1.0, gamma=100.0, nonnegative=True)
    for _ in range(50):
        a.update(0.0, 1.0, 1e-2)
    for _ in range(200):
        a.update(0.0, -50.0, 1e-2)
    assert a.lam0 >= 0.0


@settings(max_examples=100, deadline=None)
@given(errors)
def test_bounded_law_respects_bounds_and_ratios(seq: list[tuple[float, float]]) -> None:
    a = BoundedAdaptation(100.0, dead_zone=1e-4, gamma=50.0, floor=0.5, ceiling=20.0)
    lo, hi = a.bounds()
    for e, s1 in seq:
        g = a.update(e, s1, 1e-2)
        for i in range(3):
            assert lo[i] * (1 - 1e-12) <= g[i] <= hi[i] * (1 + 1e-12)
        c = g[0] / LEVANT_RATIOS[0]  # L_hat^(1/3)
        assert g[1] == pytest.approx(LEVANT_RATIOS[1] * c * c, rel=1e-9)
        assert g[2] == pytest.approx(LEVANT_RATIOS[2] * c**3, rel=1e-9)


def test_bounded_dead_zone_and_recovery() -> None:
    a = BoundedAdaptation(100.0, dead_zone=1e-4, gamma=2.0, leakage=2.0, ceiling=20.0)
    g_nom = a.gains()
    for _ in range(1000):
        assert a.update(0.9e-4, 5.0, 2e-3) == g_nom  # inside the dead zone nothing moves
    for _ in range(250):  # 0.5 s of a large error: grows, capped by the ceiling
        a.update(5e-3, 0.0, 2e-3)
    assert a.scale() == pytest.approx(2000.0)
    t = 0.0
    while a.scale() > 1.01 * 100.0:
        a.update(0.0, 0.0, 2e-3)
        t += 2e-3
        assert t < 5.0
    # ln(L / L0) decays as exp(-leakage t) from ln 20 to ln 1.01
    assert t == pytest.approx(math.log(math.log(20.0) / math.log(1.01)) / 2.0, rel=0.05)


def test_make_adapter_and_constant() -> None:
    assert isinstance(make_adapter(AdaptationSettings(law="none"), 10.0, 0), ConstantGains)
    assert isinstance(make_adapter(AdaptationSettings(law="paper"), 10.0, 1), PaperAdaptation)
    b = make_adapter(AdaptationSettings(dead_zone=(1e-3, 2e-3)), 10.0, 1)
    assert isinstance(b, BoundedAdaptation) and b.mu == 2e-3
    with pytest.raises(ValueError, match=r"observer\.adaptation: need 0 < floor <= 1 <= ceiling"):
        AdaptationSettings(floor=2.0)


def test_bounded_gains_do_not_drift_under_quantisation() -> None:
    """Short version of the 600 s benchmark (``python -m wamrt.bench.estimation``): 2 trajectory periods,
    drift measured over the last one; every gain inside its bounds."""
    r = adaptation_run("bounded", T=2 * TRAJ_PERIOD, window=TRAJ_PERIOD)
    assert r["in_bounds"]
    assert r["drift"] < 0.01, r
    assert r["trend"] < 0.01, r
