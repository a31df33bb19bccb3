"""The adaptive HOSM observer on the model plant: force recovery, velocity, discretisations, singularity."""

from __future__ import annotations

import math

import pytest

from wamrt.bench.estimation import convergence_time, force_recovery_run
from wamrt.estimation.base import Observer
from wamrt.estimation.hosm_observer import HosmObserver
from wamrt.estimation.settings import AdaptationSettings, HosmSettings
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


@pytest.mark.parametrize(
    ("friction", "smoothing", "still"),
    [
        ("smooth", 0.1, True),
        ("smooth", 0.01, False),
        ("smooth", 0.0, False),
        ("implicit", 0.1, True),
        ("implicit", 0.0, True),
    ],
)
def test_arm_at_rest_velocity_estimate(friction: str, smoothing: float, still: bool) -> None:
    """Constant measurement and a holding torque: with the smoothed Coulomb term x2hat settles at 0 only if
    the saturation is wide; the paper's sgn(x2hat) keeps a limit cycle. The implicit (backward-Euler)
    Coulomb term is still whatever the smoothing setting (it is not used)."""
    obs = HosmObserver(MODEL, HosmSettings(friction=friction, friction_smoothing=smoothing))  # type: ignore[arg-type]
    obs.reset((0.3, 1.2))
    v = 0.0
    for _ in range(1000):
        v = max(abs(x) for x in obs.update((0.3, 1.2), (-3.0, 0.4), 0.002).qd_hat)
    assert (v < 1e-4) is still, v


Q_STUCK = (0.3, 1.2)


def _stuck_run(settings: HosmSettings, offset: tuple[float, float], n: int = 2000) -> tuple[float, float]:
    """Both joints held still (constant measurement) under tau = G(q) + offset: tau_ext_hat at the end."""
    from wamrt.model.dynamics import compute_all_terms

    g = compute_all_terms(MODEL, Q_STUCK, (0.0, 0.0)).G
    tau = (g[0] + offset[0], g[1] + offset[1])
    obs = HosmObserver(MODEL, settings)
    obs.reset(Q_STUCK)
    out = obs.update(Q_STUCK, tau, 0.002)
    for _ in range(n):
        out = obs.update(Q_STUCK, tau, 0.002)
    return out.tau_ext_hat


def test_implicit_friction_absorbs_torque_below_coulomb() -> None:
    """A stuck joint with a net torque inside +-F_c: the nominal friction holds it (as stiction does), and
    the estimate stays admissible (implied friction off + tau_ext_hat within +-F_c) and bounded by the
    offset; the smoothed term instead reads the whole offset as external."""
    p = MODEL.params
    fc = (p.fc1, p.fc2)
    off = (0.5 * p.fc1, -0.5 * p.fc2)
    te = _stuck_run(HosmSettings(), off)
    for i in (0, 1):
        assert abs(off[i] + te[i]) <= fc[i] + 1e-3 and abs(te[i]) <= abs(off[i]) + 1e-3, (i, te)
    te_s = _stuck_run(HosmSettings(friction="smooth"), off)
    assert te_s[0] == pytest.approx(-off[0], rel=0.02) and te_s[1] == pytest.approx(-off[1], rel=0.02)


def test_implicit_friction_attributes_the_excess_over_coulomb() -> None:
    """Net torque beyond F_c on joints that do not move: the estimate must be admissible, i.e. the friction
    it implies, off + tau_ext_hat, lies within +-F_c per joint (so at least the excess |off| - F_c is
    attributed to the external torque). The split inside that set is not observable from the encoders."""
    p = MODEL.params
    fc = (p.fc1, p.fc2)
    off = (1.6 * p.fc1, -2.0 * p.fc2)
    te = _stuck_run(HosmSettings(), off, 4000)
    for i in (0, 1):
        assert abs(off[i] + te[i]) <= fc[i] + 1e-3, (i, te)
        assert abs(te[i]) >= abs(off[i]) - fc[i] - 1e-3, (i, te)


def test_force_cutoff_is_a_first_order_filter_of_z() -> None:
    """tau_ext_hat = M(q) zf with zf the exact first-order low-pass (corner w) of the observer's z."""
    w, h = 30.0, 0.002
    obs = HosmObserver(MODEL, HosmSettings(force_cutoff=w))
    raw = HosmObserver(MODEL)
    rows = force_recovery_run(obs, (8.0, -6.0), T=0.3)
    assert len(rows) == round(0.3 / h)
    a = 1.0 - math.exp(-w * h)
    zf = [0.0, 0.0]
    raw.reset((0.0, 0.0))
    obs2 = HosmObserver(MODEL, HosmSettings(force_cutoff=w))
    obs2.reset((-0.5, 1.9), (0.15, 0.2))
    for k in range(50):
        q = (-0.5 + 0.15 * k * h, 1.9 + 0.2 * k * h + 1e-3 * math.sin(k))
        out = obs2.update(q, (5.0 + k * 0.1, 1.0), h)
        zf = [zf[i] + a * (obs2.z[i] - zf[i]) for i in (0, 1)]
        M = obs2._M
        assert out.tau_ext_hat[0] == pytest.approx(M[0] * zf[0] + M[1] * zf[1], rel=1e-12, abs=1e-12)
        assert out.tau_ext_hat[1] == pytest.approx(M[2] * zf[0] + M[3] * zf[1], rel=1e-12, abs=1e-12)
    # The filtered force still converges to the true one (lag only).
    assert _rms_force_error(rows, 0.25) < 0.5


def test_new_settings_validated() -> None:
    with pytest.raises(ValueError, match="force_cutoff"):
        HosmObserver(MODEL, HosmSettings(force_cutoff=-1.0))
    with pytest.raises(ValueError, match="friction"):
        HosmObserver(MODEL, HosmSettings(friction="lugre"))  # type: ignore[arg-type]


def test_stribeck_term_of_an_identified_model_explains_slow_sliding() -> None:
    """Joints sliding slowly (0.03 rad/s, inside the Stribeck peak) on a plant with a known Stribeck curve
    and no external force: an observer whose nominal model has the curve reads no external torque; one on
    the Coulomb-only model reads the missing excess (F_s - F_c) exp(-(v/v_s)^2) as external."""
    from wamrt.model.dynamics import inverse_dynamics

    known = TRUE_PARAMS.with_(fc1=0.6, fs1=1.0, vs1=0.04, fc2=0.9, fs2=1.2, vs2=0.08)
    plant = PlanarWamModel.from_params(known)
    coulomb = PlanarWamModel.from_params(known.with_(fs1=0.0, fs2=0.0))
    v, h = (0.03, -0.03), 0.002
    q0 = (-0.8, 2.0)
    excess = [
        (1.0 - 0.6) * math.exp(-((v[0] / 0.04) ** 2)),
        -(1.2 - 0.9) * math.exp(-((v[1] / 0.08) ** 2)),
    ]
    for model, expected in ((plant, (0.0, 0.0)), (coulomb, (-excess[0], -excess[1]))):
        obs = HosmObserver(model)
        obs.reset(q0, v)
        for k in range(1, 1001):
            q = (q0[0] + v[0] * k * h, q0[1] + v[1] * k * h)
            qp = (q0[0] + v[0] * (k - 1) * h, q0[1] + v[1] * (k - 1) * h)
            out = obs.update(q, inverse_dynamics(plant, qp, v, (0.0, 0.0)), h)
        assert out.tau_ext_hat == pytest.approx(expected, abs=0.01), (model.stribeck, out.tau_ext_hat)
        assert out.qd_hat == pytest.approx(v, abs=1e-3)


def test_the_injection_is_the_observers_correction_toward_the_measurement() -> None:
    """An arm held still by exactly its gravity torque, its measured q1 1 mrad above the estimate: the
    observer's injection (the paper's Eq. 29 terms, ``ObserverOutput.injection``) pulls q1's rate estimate
    up, and q2's, measured where it is estimated, hardly at all; the model alone would not move either."""
    from wamrt.model.dynamics import compute_all_terms

    q0 = (-0.6, 2.0)
    obs = HosmObserver(MODEL)
    obs.reset(q0)
    g = compute_all_terms(MODEL, q0, (0.0, 0.0)).G
    out = obs.update((q0[0] + 1e-3, q0[1]), g, 0.002)
    w = out.injection
    assert w[0] > 0.0
    assert abs(w[1]) < 0.05 * w[0]
    # an observer without injection terms reports none
    from wamrt.estimation.base import ObserverOutput

    assert ObserverOutput(q0, q0, q0, q0).injection == (0.0, 0.0)
