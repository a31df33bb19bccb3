"""A cycle (``wamrt.rt.cycle.Cycle``) driven lock-step against an emulated arm, every period recorded: the
experiments' one loop (``run_cycle``) and what it records (``TraceRecorder``, ``TRACE_FIELDS``).

Compiled with the loop's modules (``wamrt.native``): the recorder runs every cycle of every experiment.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

from sim_backend.world import Truth
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import Observer
from wamrt.experiment.plant import LockstepPlant
from wamrt.model import linalg2 as la
from wamrt.model.linalg2 import Vec2
from wamrt.rt.cycle import Cycle

TRACE_FIELDS = (
    "t",
    "q_meas_1",
    "q_meas_2",
    "q_1",
    "q_2",
    "qd_1",
    "qd_2",
    "qd_hat_1",
    "qd_hat_2",
    "x_1",
    "x_2",
    "xm_1",
    "xm_2",
    "xd_1",
    "xd_2",
    "xhat_d_1",
    "xhat_d_2",
    "ref_x_1",
    "ref_x_2",
    "ref_xd_1",
    "ref_xd_2",
    "ref_xdd_1",
    "ref_xdd_2",
    "f_1",
    "f_2",
    "f_hat_1",
    "f_hat_2",
    "tau_1",
    "tau_2",
    "dtau_1",
    "dtau_2",
    "s_1",
    "s_2",
    "penetration",
    "i_e_hat_1",
    "i_e_hat_2",
    "compute_us",
)
"""Columns of the trace (suffix _1/_2: world x/z or joints q1/q2). x, xd, f, q, qd are ground truth; xm is
the nominal forward kinematics of the measured (quantised) q, the position the controllers see; i_e_hat the
daemon's own impedance error from its estimates (what its telemetry publishes)."""


class TraceRecorder:
    """Every cycle of a lock-step run into preallocated float columns (``TRACE_FIELDS``), with the shadow
    observers' estimates: each shadow is fed what the cycle's observer was (the measured q, the torque
    applied over the last period, the period)."""

    def __init__(self, n: int, shadows: Sequence[Observer]) -> None:
        self.n = n
        self.cols: dict[str, list[float]] = {k: [0.0] * n for k in TRACE_FIELDS}
        self.impedance: list[ImpedanceParams] = []
        """The effective (ramped) impedance of each cycle."""
        self.events: list[dict[str, Any]] = []
        """Every change of mode, fault or phase (t: s since activation)."""
        self._last: tuple[str, str, str] | None = None
        self.shadows = list(shadows)
        self.shadow_cols = {
            sh.name: {k: [0.0] * n for k in ("qd_hat_1", "qd_hat_2", "f_hat_1", "f_hat_2")} for sh in shadows
        }

    def record(self, k: int, cycle: Cycle, truth: Truth, compute_s: float) -> None:
        """Cycle k: the cycle's measurement, estimates, reference and torque; ground truth at its read."""
        c = self.cols
        terms = cycle.terms
        est = cycle.est
        q = cycle.q
        if cycle.active and terms is not None:
            for sh in self.shadows:
                so = sh.update(q, cycle.tau_in, cycle.dt_used, cycle.dtau_in)
                col = self.shadow_cols[sh.name]
                col["qd_hat_1"][k], col["qd_hat_2"][k] = so.qd_hat
                col["f_hat_1"][k], col["f_hat_2"][k] = so.f_ext_hat
            c["xm_1"][k], c["xm_2"][k] = terms.x
            c["xhat_d_1"][k], c["xhat_d_2"][k] = la.matvec(terms.J, est.qd_hat)
        ref = cycle.task.ref
        c["t"][k] = cycle.t - cycle.t_active
        c["q_meas_1"][k], c["q_meas_2"][k] = q
        c["q_1"][k], c["q_2"][k] = truth.q
        c["qd_1"][k], c["qd_2"][k] = truth.qd
        c["qd_hat_1"][k], c["qd_hat_2"][k] = est.qd_hat
        c["x_1"][k], c["x_2"][k] = truth.x
        c["xd_1"][k], c["xd_2"][k] = truth.xd
        c["ref_x_1"][k], c["ref_x_2"][k] = ref.x
        c["ref_xd_1"][k], c["ref_xd_2"][k] = ref.xd
        c["ref_xdd_1"][k], c["ref_xdd_2"][k] = ref.xdd
        c["f_1"][k], c["f_2"][k] = truth.f_contact
        c["f_hat_1"][k], c["f_hat_2"][k] = est.f_ext_hat
        c["tau_1"][k], c["tau_2"][k] = cycle.tau
        c["dtau_1"][k], c["dtau_2"][k] = cycle.manager.dtau
        c["s_1"][k], c["s_2"][k] = cycle.s
        c["penetration"][k] = truth.penetration
        c["i_e_hat_1"][k], c["i_e_hat_2"][k] = cycle.i_e
        c["compute_us"][k] = compute_s * 1e6
        self.impedance.append(cycle.imp)
        sup = cycle.supervisor
        key = (sup.mode.value, sup.reason, cycle.task.phase.value if cycle.active else "none")
        if key != self._last:
            self._last = key
            self.events.append({"t": round(c["t"][k], 3), "mode": key[0], "fault": key[1], "phase": key[2]})


def run_cycle(
    cycle: Cycle, plant: LockstepPlant, q0: Vec2, n: int, recorder: TraceRecorder, hold: int = 0
) -> tuple[float, str, float]:
    """The cycle against ``plant`` for n periods from rest at q0 (rad): each cycle at t = k x period (the
    daemon's lock-step clock), recorded, then one period of physics. ``hold``: periods before that in which
    the pucks already apply the idle daemon's holding torque (the live stack's activation: the pendant
    activates the safety puck, the daemon learns of it at its next safety poll). Returns (wall time s, the
    fault's reason or "", when it came, s of task time or NaN)."""
    plant.place(q0)
    cycle.driver = plant.driver
    driver = plant.driver
    for _ in range(hold):
        driver.send_torques(cycle.manager.idle(driver.read().q_planar))
        plant.advance()
    cycle.supervisor.connected()
    dt = cycle.dt
    perf = time.perf_counter
    t_start = perf()
    for k in range(n):
        c0 = perf()
        cycle.step((k + 1) * dt)
        compute = perf() - c0
        recorder.record(k, cycle, plant.truth(), compute)
        plant.advance()
    wall = perf() - t_start
    fault = cycle.supervisor.fault
    if fault is None:
        return wall, "", math.nan
    return wall, fault.reason, fault.t - cycle.t_active
