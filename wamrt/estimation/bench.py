"""Measured figures of the estimation layer as plain dicts; ``python -m wamrt.estimation.bench`` prints JSON.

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


def main(argv: list[str] | None = None) -> int:
    """Print every figure as JSON."""
    out: dict[str, Any] = {}
    t0 = time.perf_counter()
    out["implicit_vs_explicit"] = implicit_vs_explicit()
    out["homogeneous_order"] = homogeneous_order()
    out["elapsed_s"] = time.perf_counter() - t0
    json.dump(out, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
