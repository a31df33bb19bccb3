"""What the loop records: per-cycle timing in fixed rings (:class:`TimingRings`, read by benches and the
API's rolling p99 without touching the loop) and the telemetry snapshot (:func:`snapshot`, the state record
``wamrt.wire.state.Snapshot`` the publishers format)."""

from __future__ import annotations

import math
import time
from array import array
from typing import Any, Protocol

from wamrt.control.impedance import ImpedanceParams
from wamrt.model import linalg2 as la
from wamrt.model.kinematics import forward_kinematics, jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.rt.cycle import Cycle
from wamrt.wire.modes import Mode, Phase
from wamrt.wire.state import Snapshot

_ZERO: Vec2 = (0.0, 0.0)


class SnapshotSink(Protocol):
    """Where the loop puts its snapshots: a ``DropOldestQueue`` (read by a thread) or the publisher
    process's shared-memory ring (``wamrt.api.shm_ring.RingWriter``); ``put`` never blocks."""

    @property
    def dropped(self) -> int: ...
    def put(self, item: Snapshot) -> None: ...
    def get_all(self, timeout: float) -> list[Any]: ...


class TimingRings:
    """One entry per cycle, the newest overwriting the oldest; cycle ``i`` at ``i & (capacity - 1)``."""

    def __init__(self, cycles: int = 0) -> None:
        self.resize(cycles)

    def resize(self, cycles: int) -> None:
        """Room for at least ``cycles`` cycles (a power of two, at least 2^14); forgets what was recorded."""
        n = 1 << max(14, int(cycles).bit_length())
        self.capacity = n
        self.recorded = 0
        """Cycles recorded since the last resize."""
        self.period_err_us = array("d", [0.0] * n)
        """The loop's wake-up minus the cycle's scheduled release, us."""
        self.compute_us = array("d", [0.0] * n)
        """The cycle's work up to the torque frame sent, time blocked waiting for replies excluded, us."""
        self.read_us = array("d", [0.0] * n)
        """The part of ``compute_us`` spent in the driver's read (GET P and replies, no waiting), us."""
        self.decide_us = array("d", [0.0] * n)
        """The part of ``compute_us`` spent deciding the torque (observer, compensator, controller, limits);
        what is left is the torque frame's send, us."""
        self.rtt_us = array("d", [0.0] * n)
        """GET P -> fourth fresh reply, us (NaN when the set was incomplete)."""
        self.release_ns = array("q", [0] * n)
        """The cycle's scheduled release (``time.monotonic_ns``); a gap of more than one period between
        consecutive entries is the releases skipped there."""

    def record(
        self,
        period_err_us: float,
        compute_us: float,
        read_us: float,
        decide_us: float,
        rtt_us: float,
        release_ns: int,
    ) -> None:
        i = self.recorded & (self.capacity - 1)
        self.period_err_us[i] = period_err_us
        self.compute_us[i] = compute_us
        self.read_us[i] = read_us
        self.decide_us[i] = decide_us
        self.rtt_us[i] = rtt_us
        self.release_ns[i] = release_ns
        self.recorded += 1

    def record_cycle(self, started: float, cycle: Cycle, counters: LoopCounters, release_ns: int) -> None:
        """The cycle that began at ``started`` (``time.perf_counter``) and has just sent its torque; its
        compute time (waiting for replies excluded) also goes to ``counters``."""
        reading = cycle.reading
        assert reading is not None
        wait = reading.wait_s
        counters.compute_us = (time.perf_counter() - started - wait) * 1e6
        read_us = (cycle.read_s - started - wait) * 1e6
        decide_us = (cycle.decided_s - cycle.read_s) * 1e6
        self.record(
            counters.period_err_us, counters.compute_us, read_us, decide_us, reading.rtt_s * 1e6, release_ns
        )


class LoopCounters:
    """The loop's own counts and timings that a snapshot carries."""

    def __init__(self) -> None:
        self.overruns = 0
        """Missed releases since start."""
        self.late_cycles = 0
        """Cycles released late: skipped releases, or a wake-up later than ``LATE_FRACTION`` of a period."""
        self.t_late = -math.inf
        """The time of the last late cycle, s."""
        self.period_err_us = 0.0
        self.compute_us = 0.0


def snapshot(
    cycle: Cycle,
    seq: int,
    t: float,
    counters: LoopCounters,
    gains: dict[str, list[float]],
    target: ImpedanceParams,
    tank_j: float,
) -> Snapshot:
    """The state record of the cycle's last period (``t``: the sample's time, s)."""
    sup = cycle.supervisor
    reading = cycle.reading
    if sup.mode is Mode.DISCONNECTED or reading is None:
        q = qd = tau = dtau = x = xd_hat = f_hat = i_e = s = _ZERO
        x_d = xd_d = xdd_d = _ZERO
        stuck = (False, False)
        tank_j = math.nan
    else:
        est = cycle.est
        q = reading.q_planar
        qd, f_hat, tau, i_e, s = est.qd_hat, est.f_ext_hat, cycle.manager.tau, cycle.i_e, cycle.s
        dtau = cycle.manager.dtau
        x = forward_kinematics(cycle.model, q)
        xd_hat = la.matvec(jacobian(cycle.model, q), qd)
        x_d, xd_d, xdd_d = cycle.task.ref.x, cycle.task.ref.xd, cycle.task.ref.xdd
        stuck = cycle.estimator.observer.stuck
    phase = cycle.task.phase if sup.mode is Mode.ACTIVE else Phase.NONE
    return Snapshot(
        t=t,
        seq=seq,
        mode=sup.mode.value,
        controller=cycle.manager.selected,
        q=q,
        qd_hat=qd,
        tau=tau,
        dtau=dtau,
        payload_change_n=cycle.payload.change_n,
        x=x,
        x_d=x_d,
        xd_hat=xd_hat,
        f_hat=f_hat,
        i_e=i_e,
        s=s,
        gains=gains,
        imp_effective=cycle.ramp.effective,
        imp_target=target,
        tank_j=tank_j,
        period_error_us=counters.period_err_us,
        compute_us=counters.compute_us,
        overruns=counters.overruns,
        fault=sup.reason,
        t_cycle=cycle.t,
        phase=phase.value,
        xd_d=xd_d,
        xdd_d=xdd_d,
        stuck=stuck,
        incomplete_cycles=sup.incomplete_cycles,
        late_cycles=counters.late_cycles,
        t_irregular=max(sup.t_incomplete, counters.t_late),
    )
