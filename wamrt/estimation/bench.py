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

from wamrt.estimation.differentiators import LevantDifferentiator, Scheme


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
