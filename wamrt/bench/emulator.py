"""Cost of lock-step emulation: wall time of one control period (physics substeps, friction, contact and
the encoder reading included), with the tool pressed into the surface so that contact is resolved."""

from __future__ import annotations

import time
from typing import Any

from sim_backend.drivers import LockstepDriver
from sim_backend.world import ArmWorld, WorldConfig
from wamrt.model import gravity_torque, inverse_kinematics, jacobian
from wamrt.model import linalg2 as la
from wamrt.stats import percentile_sorted


def lockstep_cost(period_s: float = 0.002, cycles: int = 5000, physics_hz: float = 1000.0) -> dict[str, Any]:
    """Median / p99 / max wall time (us) of ``LockstepDriver.apply`` over ``cycles`` periods in contact."""
    w = ArmWorld(WorldConfig(physics_hz=physics_hz))
    w.reset(inverse_kinematics(w.model, (0.085, 0.5)))
    d = LockstepDriver(w, period_s)
    samples = []
    contact = 0
    for _ in range(cycles):
        j = jacobian(w.model, w.q)
        tau = la.add(gravity_torque(w.model, w.q), la.tmatvec(j, (20.0, 0.0)))
        t0 = time.perf_counter_ns()
        d.apply(tau)
        samples.append((time.perf_counter_ns() - t0) / 1000.0)
        contact += w.truth().penetration > 0.0
    w.close()
    samples.sort()
    return {
        "period_s": period_s,
        "physics_hz": physics_hz,
        "substeps": d.substeps,
        "cycles": cycles,
        "cycles_in_contact": contact,
        "us_p50": percentile_sorted(samples, 0.5),
        "us_p99": percentile_sorted(samples, 0.99),
        "us_max": samples[-1],
    }
