"""The adaptive HOSM observer on the model plant: force recovery, velocity, discretisations, singularity."""

from __future__ import annotations

import math

import pytest

from wamrt.estimation.adaptation import AdaptationSettings
from wamrt.estimation.base import Observer
from wamrt.estimation.bench import convergence_time, force_recovery_run
from wamrt.estimation.hosm_observer import HosmObserver, HosmSettings
from wamrt.model import TRUE_PARAMS, PlanarWamModel

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)


def _rms_force_error(rows, after: float) -> float:
    errs = [math.hypot(r[2][0] - r[1][0], r[2][1] - r[1][1]) for r in rows if r[0] > after]
    return math.sqrt(sum(e * e for e in errs) / len(errs))


def test_satisfies_observer_protocol() -> None:
    obs: Observer = HosmObserver(MODEL)
    obs.reset((0.1, 1.5))
    out = obs.update((0.1, 1.5), (0.0, 0.0), 0.002)
    assert len(out.qd_hat) == 2 and len(out.f_ext_hat) == 2
    g = obs.gains()
    assert set(g) == {"L", "g0", "g1", "g2"}


def test_constant_force_recovered_within_3_percent_in_half_a_second() -> None:
    """True model, no noise, constant F_ext = (8, -6) N from t = 0 while the arm moves: the estimate
    settles within 3 % of |F| in < 0.5 s and stays there."""
    f = (8.0, -6.0)
    rows = force_recovery_run(HosmObserver(MODEL), f_ext=f, rate_hz=500.0, T=1.0)
    t_conv = convergence_time(rows, 0.03)
    assert t_conv < 0.5, t_conv
    last = rows[-1]
    assert last[2] == pytest.approx(f, abs=0.03 * 10.0)
    # the velocity estimate is accurate too
    assert last[4] == pytest.approx(last[3], abs=1e-3)


def test_force_step_with_encoder_quantisation() -> None:
    """Quantised encoders, force step at 0.1 s: RMS force error after 0.6 s below 10 % of |F|."""
    rows = force_recovery_run(HosmObserver(MODEL), f_ext=(8.0, -6.0), T=1.2, quantised=True, f_on=0.1)
    assert _rms_force_error(rows, 0.6) < 1.0


def test_implicit_beats_explicit_at_500hz() -> None:
    """At 500 Hz the explicit update chatters: its force error is far larger than the implicit one's."""
    errs = {}
    for disc in ("explicit", "implicit"):
        obs = HosmObserver(MODEL, HosmSettings(discretisation=disc))  # type: ignore[arg-type]
        errs[disc] = _rms_force_error(force_recovery_run(obs, T=0.8), 0.4)
    assert errs["implicit"] * 20.0 < errs["explicit"], errs


@pytest.mark.parametrize("law", ["none", "paper", "bounded"])
def test_every_adaptation_law_recovers_the_force(law: str) -> None:
    s = HosmSettings(adaptation=AdaptationSettings(law=law))  # type: ignore[arg-type]
    rows = force_recovery_run(HosmObserver(MODEL, s), T=1.0)
    assert convergence_time(rows, 0.05) < 0.5


def test_wrong_sign_would_fail() -> None:
    """Sanity of the convention: the estimate is the force ON the tool, not its negative."""
    f = (5.0, 0.0)
    rows = force_recovery_run(HosmObserver(MODEL), f_ext=f, T=0.6)
    assert rows[-1][2][0] > 4.5


def test_output_finite_at_the_singularity() -> None:
    obs = HosmObserver(MODEL)
    q = (0.3, MODEL.q2_singular)
    obs.reset(q)
    out = obs.update(q, (1.0, 1.0), 0.002)
    for _ in range(10):
        out = obs.update(q, (1.0, 1.0), 0.002)
    assert all(math.isfinite(v) for v in (*out.f_ext_hat, *out.tau_ext_hat, *out.qd_hat))


def test_settings_validation() -> None:
    with pytest.raises(ValueError, match="discretisation"):
        HosmObserver(MODEL, HosmSettings(discretisation="rk4"))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="L"):
        HosmObserver(MODEL, HosmSettings(L=(0.0, 1.0)))


@pytest.mark.parametrize(("smoothing", "still"), [(0.1, True), (0.01, False), (0.0, False)])
def test_arm_at_rest_velocity_estimate(smoothing: float, still: bool) -> None:
    """Constant measurement and a holding torque: with the smoothed Coulomb term x2hat settles at 0; with
    the paper's sgn(x2hat) it keeps a limit cycle (the reason for the default)."""
    obs = HosmObserver(MODEL, HosmSettings(friction_smoothing=smoothing))
    obs.reset((0.3, 1.2))
    v = 0.0
    for _ in range(1000):
        v = max(abs(x) for x in obs.update((0.3, 1.2), (-3.0, 0.4), 0.002).qd_hat)
    assert (v < 1e-4) is still, v
