"""One control period, the same for the live loop, the lock-step runs and every experiment:

    read -> supervise -> estimate -> sequence -> control -> limit -> send

Where each decision is made: the mode and the faults in the supervisor (``wamrt.rt.supervisor``), what to
track in the task sequencer (``wamrt.rt.sequencer``), the torque in the controller manager
(``wamrt.rt.manager``), its limit in the manager's ``emit`` (the supervisor's ``TorqueLimit``). The cycle
only calls them in order; it owns the period's bookkeeping (the time since the last complete reading) and
what a recorder reads afterwards (the attributes below).

The arm is reached through an :class:`ArmDriver`: the host driver over the CAN puck protocol
(``wamrt.protocol.host_driver.HostDriver``), or an in-process plant for lock-step experiments.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any, Protocol

from wamrt.control.impedance import ImpedanceParams, impedance_error
from wamrt.control.impedance_tuning import ImpedanceRamp
from wamrt.estimation.base import ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import DynamicsTerms
from wamrt.model.kinematics import forward_kinematics
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.protocol.host_driver import JointReading
from wamrt.rt.estimator import Estimator
from wamrt.rt.manager import ControllerManager
from wamrt.rt.payload_watch import PayloadWatch
from wamrt.rt.sequencer import Task, TaskSequencer
from wamrt.rt.supervisor import FaultKind, Supervisor, Verdict
from wamrt.wire.modes import Mode

log = logging.getLogger(__name__)

ZERO: Vec2 = (0.0, 0.0)


class ArmDriver(Protocol):
    """What the cycle needs of the arm (``HostDriver`` is the reference implementation)."""

    def read(self) -> JointReading:
        """This cycle's joint reading (GET P and the replies; safety state and events)."""
        ...

    def send_torques(self, tau: tuple[float, float]) -> None:
        """The planar joint torques (N m) for this cycle."""

    def set_idle(self) -> None:
        """Motor pucks to MODE idle (a fault's safe state)."""

    @property
    def vl2_m_s(self) -> float:
        """The safety puck's velocity fault limit for the elbow and the tool, m/s (0: none or unknown)."""
        ...


class Cycle:
    """The cycle of one arm and what its last period computed (world x-z; rad, rad/s, N m, N)."""

    def __init__(
        self,
        model: PlanarWamModel,
        driver: ArmDriver | None,
        supervisor: Supervisor,
        estimator: Estimator,
        sequencer: TaskSequencer,
        manager: ControllerManager,
        ramp: ImpedanceRamp,
        rate_hz: float,
        hold_cycles: int,
        report: Callable[[str, dict[str, Any]], None] = lambda kind, detail: None,
    ) -> None:
        self.model = model
        self._report = report
        self.driver = driver
        self.supervisor = supervisor
        self.estimator = estimator
        self.sequencer = sequencer
        self.manager = manager
        self.ramp = ramp
        self.dt = 1.0 / rate_hz
        self._max_gap = (hold_cycles + 2) * self.dt
        self.t = 0.0
        """This cycle's time, s (the loop's wake-up live, cycle x period lock-step)."""
        self._t_fresh = 0.0
        self.t_active = 0.0
        """When the arm was last activated, s (``t``'s clock)."""
        self.dt_used = self.dt
        """The period the observer advanced by this cycle, s."""
        self.reading: JointReading | None = None
        self.q: Vec2 = ZERO
        self.tau_in: Vec2 = ZERO
        """The torque the observer was told was applied over the last period (N m), and its compensator part
        ``dtau_in``: what shadow observers are fed."""
        self.dtau_in: Vec2 = ZERO
        self.terms: DynamicsTerms | None = None
        self.imp: ImpedanceParams = ramp.effective
        self.i_e: Vec2 = ZERO
        """The impedance error from the estimates (N)."""
        self.s: Vec2 = ZERO
        self.tau: Vec2 = ZERO
        """The torque sent (N m)."""
        self._prev_xd_hat: Vec2 = ZERO
        self.read_s = 0.0
        """``time.perf_counter`` when the last reading was in (the benches split a cycle's compute time)."""
        self.decided_s = 0.0
        """``time.perf_counter`` when the last torque was decided."""
        self.payload = PayloadWatch()
        """A persistent free-space force (a payload changed since the gravity calibration?)."""

    @property
    def est(self) -> ObserverOutput:
        return self.estimator.est

    @property
    def task(self) -> Task:
        return self.sequencer.last

    def step(self, t: float) -> JointReading:
        """One period at time t (s): read, decide, send. Returns the reading."""
        driver = self.driver
        if driver is None:
            raise RuntimeError("the cycle has no driver (the bus session is not up)")
        self.t = t
        reading = driver.read()
        self.read_s = time.perf_counter()
        self.reading = reading
        tau = self.decide(reading)
        self.decided_s = time.perf_counter()
        if self.supervisor.new_fault:
            self.supervisor.new_fault = False
            try:
                driver.set_idle()
            except Exception as e:  # the bus may be the thing that failed
                log.warning("could not set the pucks idle: %s", e)
        driver.send_torques(tau)
        self.tau = tau
        return reading

    def decide(self, reading: JointReading) -> Vec2:
        """The torque to send for this reading (limited)."""
        sup, mgr, t = self.supervisor, self.manager, self.t
        verdict = sup.review(reading, t)
        if verdict is Verdict.STOP:
            return mgr.stop()
        if verdict is Verdict.HOLD:
            return mgr.hold()
        q = reading.q_planar
        dt = self._advance_fresh()
        if verdict is Verdict.IDLE:
            self.sequencer.stop()
            self.estimator.rest(q)
            self.ramp.snap()
            return mgr.idle(q)
        if verdict is Verdict.ACTIVATE:
            self.estimator.reset(q)
            self.payload.reset()
            mgr.start(q)
        self.q, self.tau_in, self.dtau_in = q, mgr.tau, mgr.dtau
        est, terms = self.estimator.update(q, mgr.tau, dt, mgr.dtau, self.sequencer.free_motion)
        self.terms = terms
        if verdict is Verdict.ACTIVATE or self.sequencer.restart_requested:
            self.t_active = t
            self.sequencer.start(q, terms.x, self.driver.vl2_m_s if self.driver is not None else 0.0)
        stuck = self.estimator.observer.stuck
        task = self.sequencer.next(t - self.t_active, q, mgr.tracking, stuck)
        if task.handover:
            self.estimator.reset(q, est.qd_hat)
        mgr.follow(task)
        self.payload.update(t, est.f_ext_hat[1], task.move)
        xd_hat = la.matvec(terms.J, est.qd_hat)
        imp = self.ramp.update(dt, la.sub(terms.x, task.ref.x), la.sub(xd_hat, task.ref.xd))
        self.imp = imp
        if not sup.check_motion(est.qd_hat, terms.x, t):
            return mgr.stop()
        tau = self._control(dt, q, est, terms, task, imp, stuck)
        if tau is None or not sup.check_output(tau, est.f_ext_hat, t):
            return mgr.stop()
        self._impedance_error(imp, terms.x, xd_hat, est.f_ext_hat, task, dt)
        return mgr.emit(tau)

    def _advance_fresh(self) -> float:
        """The period actually elapsed since the last complete reading (incomplete cycles and skipped
        releases included), bounded so that a long gap does not become one huge step, s."""
        gap = self.t - self._t_fresh
        self._t_fresh = self.t
        self.dt_used = gap if 0.0 < gap < self._max_gap else self.dt
        return self.dt_used

    def _control(
        self,
        dt: float,
        q: Vec2,
        est: ObserverOutput,
        terms: DynamicsTerms,
        task: Task,
        imp: ImpedanceParams,
        stuck: tuple[bool, bool],
    ) -> Vec2 | None:
        """The manager's torque; on a controller's exception, the gravity compensation's (None: that one
        failed, a fault)."""
        mgr = self.manager
        t = self.t - self.t_active
        try:
            return mgr.control(t, dt, q, est, terms, task, imp, stuck)
        except Exception as e:
            name = mgr.selected
            log.exception("controller %s failed", name)
            self._report("controller", {"failed": name, "error": str(e)})
            if not mgr.fall_back():
                self.supervisor.fail(FaultKind.CONTROLLER, f"controller failed: {e}", self.t)
                return None
            self.sequencer.end_move()
            task = Task(task.ref, task.phase, None, False, False, False)
            return mgr.control(t, dt, q, est, terms, task, imp, stuck)

    def _impedance_error(
        self, imp: ImpedanceParams, x: Vec2, xd_hat: Vec2, f_hat: Vec2, task: Task, dt: float
    ) -> None:
        xdd_hat = la.scale(1.0 / dt, la.sub(xd_hat, self._prev_xd_hat))
        self._prev_xd_hat = xd_hat
        ref = task.ref
        self.i_e = impedance_error(imp, x, xd_hat, xdd_hat, ref.x, ref.xd, ref.xdd, f_hat)
        self.s = self.manager.s

    @property
    def x(self) -> Vec2:
        """The tool point of the last measured pose (nominal kinematics), m."""
        return forward_kinematics(self.model, self.q)

    @property
    def active(self) -> bool:
        return self.supervisor.mode is Mode.ACTIVE
