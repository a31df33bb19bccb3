"""Measured figures of the estimation layer as plain dicts; ``python -m wamrt.bench.estimation`` prints JSON.

- ``implicit_vs_explicit``: chattering at 1 kHz with gains L-overestimated 100x on y = sin t;
- ``homogeneous_order``: log-log slope of the velocity error against the step (no noise);
- ``adaptation_drift``: gain drift of the bounded and the paper's laws on a quantised joint trajectory;
- ``force_recovery``: the HOSM observer's constant-force convergence on the true model;
- ``update_cost``: microseconds per ``update`` of each observer.

Every function computes its figure from scratch; nothing here is a stored result.
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

from wamrt.estimation.base import Observer
from wamrt.estimation.differentiators import LevantDifferentiator, Scheme
from wamrt.model.dynamics import forward_dynamics, inverse_dynamics
from wamrt.model.kinematics import jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import TRUE_PARAMS


def _sin_run(
    scheme: Scheme, h: float, L: float, T: float, t_skip: float
) -> tuple[float, float, float, float, float]:
    """Differentiate y = sin t. Returns (max |z1 - cos|, max |z2 + sin|, mean |dz1|, mean |dz2|,
    mean |d(z1 - cos)|) over t > t_skip."""
    d = LevantDifferentiator(L, scheme)
    d.reset(0.0, 1.0, 0.0)
    n = round(T / h)
    e1 = e2 = s1 = s2 = s3 = 0.0
    p1 = p2 = p3 = 0.0
    cnt = 0
    for k in range(1, n + 1):
        t = k * h
        _, z1, z2 = d.update(math.sin(t), h)
        c = math.cos(t)
        ez = z1 - c
        if t > t_skip:
            e1 = max(e1, abs(ez))
            e2 = max(e2, abs(z2 + math.sin(t)))
            s1 += abs(z1 - p1)
            s2 += abs(z2 - p2)
            s3 += abs(ez - p3)
            cnt += 1
        p1, p2, p3 = z1, z2, ez
    return (e1, e2, s1 / cnt, s2 / cnt, s3 / cnt)


def implicit_vs_explicit(
    rate_hz: float = 1000.0, overestimate: float = 100.0, T: float = 6.0
) -> dict[str, float]:
    """Chattering of explicit vs implicit RED on y = sin t (true L = 1, gains built for 2 * overestimate).

    ``step_ratio_f2``: mean |output step| of the second-derivative output, explicit / implicit;
    ``step_ratio_velocity_error``: mean |step of (z1 - y')|, explicit / implicit.
    """
    h = 1.0 / rate_hz
    L = 2.0 * overestimate
    ex = _sin_run("explicit", h, L, T, 2.0)
    im = _sin_run("implicit", h, L, T, 2.0)
    return {
        "rate_hz": rate_hz,
        "overestimate": overestimate,
        "explicit_mean_step_f2": ex[3],
        "implicit_mean_step_f2": im[3],
        "step_ratio_f2": ex[3] / im[3],
        "explicit_mean_step_velocity_error": ex[4],
        "implicit_mean_step_velocity_error": im[4],
        "step_ratio_velocity_error": ex[4] / im[4],
        "explicit_max_velocity_error": ex[0],
        "implicit_max_velocity_error": im[0],
    }


def velocity_error_slope(
    scheme: Scheme, steps: tuple[float, ...] = (4e-3, 2e-3, 1e-3, 5e-4), L: float = 2.0, T: float = 8.0
) -> tuple[float, list[float]]:
    """Least-squares slope of log(max velocity error) against log(h) on y = sin t, and the errors."""
    errs = [_sin_run(scheme, h, L, T, 4.0)[0] for h in steps]
    xs = [math.log(h) for h in steps]
    ys = [math.log(e) for e in errs]
    mx = sum(xs) / len(xs)
    my = sum(ys) / len(ys)
    slope = sum((x - mx) * (y - my) for x, y in zip(xs, ys, strict=True)) / sum((x - mx) ** 2 for x in xs)
    return slope, errs


def homogeneous_order() -> dict[str, Any]:
    """Velocity-error order of the homogeneous and explicit schemes (steps 4, 2, 1, 0.5 ms)."""
    sh, eh = velocity_error_slope("homogeneous")
    se, ee = velocity_error_slope("explicit")
    return {
        "steps_s": [4e-3, 2e-3, 1e-3, 5e-4],
        "homogeneous_slope": sh,
        "homogeneous_errors": eh,
        "explicit_slope": se,
        "explicit_errors": ee,
    }


class ModelPlant:
    """The rigid-body model as a plant: RK4 substeps of ``forward_dynamics`` (friction included) with the
    torque held over each control period and a constant external force F_ext (N, world x-z) on the tool."""

    def __init__(self, model: PlanarWamModel, q: Vec2, qd: Vec2, substeps: int = 4) -> None:
        self.model = model
        self.q = q
        self.qd = qd
        self.t = 0.0
        self.substeps = substeps

    def _acc(self, q: Vec2, qd: Vec2, tau: Vec2, f_ext: Vec2) -> Vec2:
        J = jacobian(self.model, q)
        te = (J[0] * f_ext[0] + J[2] * f_ext[1], J[1] * f_ext[0] + J[3] * f_ext[1])
        return forward_dynamics(self.model, q, qd, tau, True, te)

    def step(self, tau: Vec2, f_ext: Vec2, period: float) -> None:
        h = period / self.substeps
        q, v = self.q, self.qd
        for _ in range(self.substeps):
            a1 = self._acc(q, v, tau, f_ext)
            q2 = (q[0] + 0.5 * h * v[0], q[1] + 0.5 * h * v[1])
            v2 = (v[0] + 0.5 * h * a1[0], v[1] + 0.5 * h * a1[1])
            a2 = self._acc(q2, v2, tau, f_ext)
            q3 = (q[0] + 0.5 * h * v2[0], q[1] + 0.5 * h * v2[1])
            v3 = (v[0] + 0.5 * h * a2[0], v[1] + 0.5 * h * a2[1])
            a3 = self._acc(q3, v3, tau, f_ext)
            q4 = (q[0] + h * v3[0], q[1] + h * v3[1])
            v4 = (v[0] + h * a3[0], v[1] + h * a3[1])
            a4 = self._acc(q4, v4, tau, f_ext)
            q = (
                q[0] + h / 6.0 * (v[0] + 2.0 * v2[0] + 2.0 * v3[0] + v4[0]),
                q[1] + h / 6.0 * (v[1] + 2.0 * v2[1] + 2.0 * v3[1] + v4[1]),
            )
            v = (
                v[0] + h / 6.0 * (a1[0] + 2.0 * a2[0] + 2.0 * a3[0] + a4[0]),
                v[1] + h / 6.0 * (a1[1] + 2.0 * a2[1] + 2.0 * a3[1] + a4[1]),
            )
        self.q, self.qd = q, v
        self.t += period


RAMP_Q0: Vec2 = (-0.5, 1.9)
"""Start of the force-recovery run (rad), near the paper's phase-2 posture."""
RAMP_QD: Vec2 = (0.15, 0.2)
"""Constant joint rates of the run (rad/s): no velocity reversal, so Coulomb friction is smooth."""


def force_recovery_run(
    observer: Observer,
    f_ext: Vec2 = (8.0, -6.0),
    rate_hz: float = 500.0,
    T: float = 1.0,
    quantised: bool = False,
    model: PlanarWamModel | None = None,
    f_on: float = 0.0,
    plant: ModelPlant | None = None,
) -> list[tuple[float, Vec2, Vec2, Vec2, Vec2]]:
    """Run ``observer`` on the model plant moving at constant joint rates (PD + inverse dynamics on the
    true state) with a constant F_ext switched on at ``f_on`` (s). ``plant`` (started at ``RAMP_Q0``,
    ``RAMP_QD``) may be passed so that test probes can read its state.

    Returns rows (t, f_ext_true, f_ext_hat, qd_true, qd_hat).
    """
    from sim_backend.encoders import quantise

    m = model or PlanarWamModel.from_params(TRUE_PARAMS)
    if plant is None:
        plant = ModelPlant(m, RAMP_Q0, RAMP_QD)
    h = 1.0 / rate_hz
    observer.reset(quantise(RAMP_Q0) if quantised else RAMP_Q0, RAMP_QD)
    kp, kd = (400.0, 60.0), (40.0, 4.0)
    rows: list[tuple[float, Vec2, Vec2, Vec2, Vec2]] = []
    for k in range(round(T / h)):
        t = k * h
        qr = (RAMP_Q0[0] + RAMP_QD[0] * t, RAMP_Q0[1] + RAMP_QD[1] * t)
        ff = inverse_dynamics(m, qr, RAMP_QD, (0.0, 0.0))
        q, qd = plant.q, plant.qd
        tau = (
            ff[0] + kp[0] * (qr[0] - q[0]) + kd[0] * (RAMP_QD[0] - qd[0]),
            ff[1] + kp[1] * (qr[1] - q[1]) + kd[1] * (RAMP_QD[1] - qd[1]),
        )
        fe = f_ext if t >= f_on else (0.0, 0.0)
        plant.step(tau, fe, h)
        qm = quantise(plant.q) if quantised else plant.q
        out = observer.update(qm, tau, h)
        rows.append((plant.t, fe, out.f_ext_hat, plant.qd, out.qd_hat))
    return rows


def convergence_time(
    rows: list[tuple[float, Vec2, Vec2, Vec2, Vec2]], rel_tol: float, after: float = 0.0
) -> float:
    """The time after which |F_hat - F| <= rel_tol |F| holds to the end (inf if it never settles)."""
    t_last_bad = after
    for t, fe, fh, _, _ in rows:
        if t < after:
            continue
        nf = math.hypot(fe[0], fe[1])
        if math.hypot(fh[0] - fe[0], fh[1] - fe[1]) > rel_tol * nf:
            t_last_bad = t
    if rows and t_last_bad >= rows[-1][0]:
        return math.inf
    return t_last_bad - after


TRAJ_PERIOD = 30.0
"""Common period (s) of the adaptation run's joint trajectory (joint periods 10 s and 7.5 s)."""


def adaptation_run(
    law: str, T: float = 600.0, rate_hz: float = 500.0, window: float | None = None
) -> dict[str, Any]:
    """Gain drift of the HOSM observer's adaptation on a quantised smooth joint trajectory.

    The true model is the observer's model; the trajectory q(t) = (-0.5 + 0.3 sin(2 pi t / 10),
    1.9 + 0.3 sin(2 pi t / 7.5)) (rad, common period 30 s) is measured through
    ``sim_backend.encoders.quantise``; tau is the inverse dynamics at the start of each period (zero-order
    hold). The observer's disturbances are thus the encoder quantisation, the hold and the Coulomb-friction
    mismatch at each velocity reversal (sgn x2hat vs sgn qd), which the bounded law answers by a short rise
    of L_hat. Over the final ``window`` (default T / 2; use multiples of 30 s so that its ends are at the
    same phase of the trajectory), per gain g (g0, g1, g2 of both joints), maximised over the gains:

    - ``drift`` = |g(T) - g(T - window)| / g(T - window)  (same phase: a secular change);
    - ``trend`` = |mean of g over the 2nd half - mean over the 1st half| / mean over the 1st half;
    - ``spread`` = (max - min of g over the window) / g(T - window)  (event responses included).

    ``in_bounds``: every gain stayed inside the projection's bounds for the whole run (bounded law).
    """
    from sim_backend.encoders import quantise
    from wamrt.estimation.adaptation import BoundedAdaptation
    from wamrt.estimation.hosm_observer import HosmObserver
    from wamrt.estimation.settings import AdaptationSettings, HosmSettings

    m = PlanarWamModel.from_params(TRUE_PARAMS)
    obs = HosmObserver(m, HosmSettings(adaptation=AdaptationSettings(law=law)))  # type: ignore[arg-type]
    h = 1.0 / rate_hz
    n = round(T / h)
    w = T / 2.0 if window is None else window
    k_w = n - round(w / h)
    k_half = n - round(w / h / 2.0)
    a1, w1, a2, w2 = 0.3, 2.0 * math.pi / 10.0, 0.3, 2.0 * math.pi / 7.5
    obs.reset(quantise((-0.5, 1.9)), (a1 * w1, a2 * w2))
    bounds = [a.bounds() if isinstance(a, BoundedAdaptation) else None for a in obs.adapters]
    in_bounds = True
    lo = [math.inf] * 6
    hi = [-math.inf] * 6
    sum1 = [0.0] * 6
    sum2 = [0.0] * 6
    n1 = n2 = 0
    start: list[float] = []
    sin, cos = math.sin, math.cos
    t0 = time.perf_counter()
    for k in range(n):
        t = k * h
        s1, c1, s2, c2 = sin(w1 * t), cos(w1 * t), sin(w2 * t), cos(w2 * t)
        q = (-0.5 + a1 * s1, 1.9 + a2 * s2)
        qd = (a1 * w1 * c1, a2 * w2 * c2)
        qdd = (-a1 * w1 * w1 * s1, -a2 * w2 * w2 * s2)
        tau = inverse_dynamics(m, q, qd, qdd)
        tn = t + h
        obs.update(quantise((-0.5 + a1 * sin(w1 * tn), 1.9 + a2 * sin(w2 * tn))), tau, h)
        g = obs.injection_gains
        flat = (g[0][0], g[0][1], g[0][2], g[1][0], g[1][1], g[1][2])
        for j in (0, 1):
            b = bounds[j]
            if b is not None:
                gj = g[j]
                for i in (0, 1, 2):
                    if not (b[0][i] * (1 - 1e-12) <= gj[i] <= b[1][i] * (1 + 1e-12)):
                        in_bounds = False
        if k + 1 == k_w:
            start = list(flat)
        if k + 1 > k_w:
            half = sum1 if k + 1 <= k_half else sum2
            if k + 1 <= k_half:
                n1 += 1
            else:
                n2 += 1
            for i in range(6):
                v = flat[i]
                half[i] += v
                if v < lo[i]:
                    lo[i] = v
                if v > hi[i]:
                    hi[i] = v
    elapsed = time.perf_counter() - t0
    g = obs.injection_gains
    end = [g[0][0], g[0][1], g[0][2], g[1][0], g[1][1], g[1][2]]
    drift = max(abs(e - s) / abs(s) for e, s in zip(end, start, strict=True))
    spread = max((b - a) / abs(s) for a, b, s in zip(lo, hi, start, strict=True))
    trend = max(abs(b / n2 - a / n1) / abs(a / n1) for a, b in zip(sum1, sum2, strict=True))
    return {
        "law": law,
        "T_s": T,
        "window_s": w,
        "rate_hz": rate_hz,
        "drift": drift,
        "trend": trend,
        "spread": spread,
        "in_bounds": in_bounds,
        "gains_start_of_window": start,
        "gains_end": end,
        "L_end": obs.gains()["L"],
        "us_per_step_incl_plant": elapsed / n * 1e6,
    }


def adaptation_drift(T: float = 600.0, rate_hz: float = 500.0) -> dict[str, Any]:
    """The bounded law against the paper's raw laws over the last T / 2 of a T-second quantised run."""
    return {"bounded": adaptation_run("bounded", T, rate_hz), "paper": adaptation_run("paper", T, rate_hz)}


def force_recovery(rate_hz: float = 500.0) -> dict[str, Any]:
    """Constant F_ext = (8, -6) N on the true model: 3 % settling time of every HOSM discretisation (noise
    free, force from t = 0), and RMS force error after 0.6 s with quantised encoders and a step at 0.1 s
    for the HOSM schemes and the GMO (FD velocity)."""
    from wamrt.estimation.factory import make_observer

    m = PlanarWamModel.from_params(TRUE_PARAMS)
    f = (8.0, -6.0)
    out: dict[str, Any] = {"f_ext": list(f), "rate_hz": rate_hz}
    for disc in ("implicit", "homogeneous", "explicit"):
        rows = force_recovery_run(
            make_observer("hosm", m, {"discretisation": disc}, rate_hz), f, rate_hz, 1.0
        )
        out[f"hosm_{disc}_settle_3pct_s"] = convergence_time(rows, 0.03)
        out[f"hosm_{disc}_rms_error_noise_free_N"] = _rms_error(rows, 0.5)
    for kind, table in (
        ("hosm_implicit", {"discretisation": "implicit"}),
        ("hosm_homogeneous", {"discretisation": "homogeneous"}),
        ("gmo_fd", {"kind": "gmo"}),
    ):
        obs = make_observer(kind.split("_")[0], m, table, rate_hz)
        rows = force_recovery_run(obs, f, rate_hz, 1.2, quantised=True, f_on=0.1)
        out[f"{kind}_rms_error_quantised_N"] = _rms_error(rows, 0.6)
        out[f"{kind}_settle_10pct_after_step_s"] = convergence_time(rows, 0.10, after=0.1)
    return out


def _rms_error(rows: list[tuple[float, Vec2, Vec2, Vec2, Vec2]], after: float) -> float:
    errs = [(r[2][0] - r[1][0]) ** 2 + (r[2][1] - r[1][1]) ** 2 for r in rows if r[0] > after]
    return math.sqrt(sum(errs) / len(errs))


def update_cost(n: int = 20000) -> dict[str, float]:
    """Microseconds per ``update`` (best of 3 runs of n updates on a moving input) of each observer."""
    from wamrt.estimation.factory import make_observer

    m = PlanarWamModel.from_params(TRUE_PARAMS)
    out: dict[str, float] = {}
    cases: list[tuple[str, str, dict[str, Any]]] = [
        ("hosm_implicit", "hosm", {"discretisation": "implicit"}),
        ("hosm_homogeneous", "hosm", {"discretisation": "homogeneous"}),
        ("hosm_explicit", "hosm", {"discretisation": "explicit"}),
        ("hosm_implicit_paper_law", "hosm", {"adaptation": {"law": "paper"}}),
        ("gmo_fd", "gmo", {"kind": "gmo"}),
        ("gmo_hosm", "gmo", {"gmo": {"velocity": "hosm"}}),
        ("fd", "fd", {}),
    ]
    h = 0.002
    for name, kind, table in cases:
        obs = make_observer(kind, m, table, 500.0)
        best = math.inf
        for _ in range(3):
            obs.reset((-0.5, 1.9), (0.1, 0.1))
            t0 = time.perf_counter()
            for k in range(n):
                d = 1e-4 * k
                obs.update((-0.5 + d, 1.9 + d), (5.0, 1.0), h)
            best = min(best, time.perf_counter() - t0)
        out[name] = best / n * 1e6
    return out


def run_all(adaptation_s: float = 600.0) -> dict[str, Any]:
    """Every estimation figure (the adaptation drift over an ``adaptation_s`` run)."""
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    out["implicit_vs_explicit"] = implicit_vs_explicit()
    out["homogeneous_order"] = homogeneous_order()
    out["force_recovery"] = force_recovery()
    out["update_cost_us"] = update_cost()
    out["adaptation_drift"] = adaptation_drift(adaptation_s)
    out["elapsed_s"] = time.perf_counter() - t0
    return out


def main(argv: list[str] | None = None) -> int:
    """Print every figure as JSON (``--quick``: a 60 s adaptation run instead of 600 s)."""
    args = sys.argv[1:] if argv is None else argv
    out = run_all(60.0 if "--quick" in args else 600.0)
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
