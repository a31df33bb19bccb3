"""The control daemon: host driver, observer, compensator and the active controller in one fixed-rate loop.

Threads:
- the loop thread (``run``): waits for each absolute release, reads the arm (5 frames), computes, sends
  the torque frame, records timing. It never blocks on anything but the bus deadline and never formats
  JSON or talks Zenoh;
- callers (RPC handlers, tests) use the thread-safe request methods, which validate, then hand the change
  to the loop through latest-value slots and wait for the loop to apply it at a cycle boundary;
- telemetry leaves through a bounded drop-oldest queue (``telemetry``) read by another thread.

Modes: ``disconnected`` (start-up not done or failed; retried), ``idle`` (safety puck idle: the pucks ignore
torques; the daemon sends the holding torque, gravity of the nominal model, so that activation starts there),
``active`` (safety puck active: the controller runs), ``fault`` (zero torque, pucks set to MODE idle; needs
an explicit ``reset_fault``). Faults: replies lost for more than ``loop.hold_cycles`` cycles (the last
command is held meanwhile), safety-puck faults and E-stop, joint velocity and workspace limits, a
non-finite value anywhere in the loop, a controller exception (which first falls back to gravity
compensation). Torque commands are clamped to ``safety.torque_limit``.
"""

from __future__ import annotations

import collections
import gc
import logging
import math
import threading
import time
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from wamrt.config import ConfigError, ProcessConfig
from wamrt.control.factory import CONTROLLER_NAMES, TRACKING_NAMES, make_controller, make_mover
from wamrt.control.impedance import ImpedanceParams, impedance_error
from wamrt.control.impedance_tuning import (
    EnergyTank,
    ImpedanceBounds,
    ImpedanceRamp,
    ImpedanceRequestError,
    validate_request,
)
from wamrt.estimation.base import ObserverOutput
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import gravity_torque
from wamrt.model.kinematics import forward_kinematics, jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.protocol.host_driver import EventKind, HostDriver, JointReading, LinkState
from wamrt.protocol.properties import SafetyMode
from wamrt.rt.handoff import DropOldestQueue
from wamrt.rt.pipeline import ControlPipeline, TorqueCompensator
from wamrt.rt.reference import LoopingReference
from wamrt.rt.scheduler import FixedRateClock
from wamrt.rt.state import Snapshot
from wamrt.trajectory import CartesianRef

log = logging.getLogger(__name__)

_NOT_HELD = (False, False)
START_FREE_S = (0.2, 0.5)
"""After a joint-space move hands the arm to the task at rest, the observer keeps its free-motion friction
treatment for the first of these (s), then until no joint is held, for at most the second: the arm is in
free space until it has moved."""
LATE_FRACTION = 0.25
"""A cycle whose wake-up comes later than this fraction of a period after its release counts as late."""


class SnapshotSink(Protocol):
    """Where the loop puts its snapshots: a ``DropOldestQueue`` (read by a thread) or the publisher
    process's shared-memory ring (``wamrt.api.shm_ring.RingWriter``); ``put`` never blocks."""

    @property
    def dropped(self) -> int: ...
    def put(self, item: Snapshot) -> None: ...
    def get_all(self, timeout: float) -> list[Any]: ...


class RequestRejectedError(ValueError):
    """A rejected operator request; the message is the reason."""


@dataclass
class _Request:
    kind: str
    value: Any
    done: threading.Event
    result: dict[str, Any] | None = None
    error: str | None = None


class ControlDaemon:
    """One arm's control loop."""

    def __init__(
        self,
        config: ProcessConfig,
        link_factory: Callable[[], HostDriver],
        model: PlanarWamModel,
        compensator: TorqueCompensator | None = None,
        observer_factory: Callable[[], Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.cfg = config
        sl = config.safety
        # The loop's limits as plain attributes of this (compiled) class: a read through the configuration's
        # dataclasses is a generic attribute lookup per field per cycle.
        self._torque_limit: Vec2 = (sl.torque_limit[0], sl.torque_limit[1])
        self._velocity_limit: Vec2 = (sl.velocity_limit[0], sl.velocity_limit[1])
        self._workspace_x: Vec2 = (sl.workspace_x[0], sl.workspace_x[1])
        self._workspace_z: Vec2 = (sl.workspace_z[0], sl.workspace_z[1])
        self._hold_limit: int = config.loop.hold_cycles
        self.rate_hz = config.loop.rate_hz
        self.dt = 1.0 / self.rate_hz
        self.model = model
        self._link_factory = link_factory
        self.link: HostDriver | None = None
        """The arm's host driver (a concrete class: the loop's calls into it are then direct calls of
        compiled code, see ``wamrt.native``)."""
        self._clock = clock
        self._observer_factory = observer_factory or self._configured_observer
        if config.daemon.controller not in CONTROLLER_NAMES:
            raise ConfigError(f"daemon.controller: unknown controller {config.daemon.controller!r}")
        self._controllers = {
            name: make_controller(name, model, dict(config.controller)) for name in CONTROLLER_NAMES
        }
        self.controller_name = config.daemon.controller
        self._mover = make_mover(model, dict(config.controller))
        self._moving = False
        """The pipeline runs the joint-space move (the reference's approach and return segments, while a
        tracking controller is selected: it takes over again when the move ends)."""
        self._start_free_at = -1.0
        """When the task started from rest after a joint-space move, t (s since activation), while the
        observer still treats the arm as in free motion (< 0: not)."""
        self._q: Vec2 = (0.0, 0.0)
        self._qd_hat: Vec2 = (0.0, 0.0)
        self.phase = "hold"
        """The reference's segment this cycle (``wamrt.rt.reference.PHASES``), or hold."""
        self.pipeline = ControlPipeline(
            model,
            self._observer_factory(),
            self._controllers[self.controller_name],
            compensator,
            config.daemon.switch_blend_s,
        )
        lim = config.impedance_limits
        self.bounds = ImpedanceBounds(lim.M_d_min, lim.M_d_max, lim.B_d_max, lim.K_d_max)
        tank = EnergyTank(lim.tank_initial_j, lim.tank_max_j) if lim.energy_tank else None
        self.ramp = ImpedanceRamp(ImpedanceParams(*config.impedance.matrices()), lim.ramp_time_s, tank)
        self.mode = "disconnected"
        self.fault = ""
        self.fault_at = 0.0
        """When the current (or last) fault was raised, s on the daemon's clock (``time.monotonic`` unless
        a lock-step clock is given); 0 before the first."""
        self.seq = 0
        self.cycle = 0
        self.telemetry: SnapshotSink = DropOldestQueue[Snapshot](256)
        self.events: DropOldestQueue[dict[str, Any]] = DropOldestQueue(256)
        self._requests: collections.deque[_Request] = collections.deque()
        self._req_lock = threading.Lock()
        self._stop = threading.Event()
        self._loop_thread: threading.Thread | None = None
        self._decim = max(1, round(self.rate_hz / config.telemetry.rate_hz))
        self._snapshot_due = False
        """An operator request was applied this cycle: publish its effect now, not at the next decimated
        sample (up to 1 / telemetry rate later)."""
        # Timing rings, one entry per cycle, the newest overwriting the oldest; sized by ``resize_rings``.
        self._ring_n = 0
        self._ring_i = 0
        self.period_err_us = array("d")
        """Per cycle, us: the loop's wake-up minus the cycle's scheduled release."""
        self.compute_us = array("d")
        """Per cycle, us: the cycle's work up to the torque frame sent, time blocked waiting for replies
        excluded."""
        self.read_us = array("d")
        """Per cycle, us: the part of ``compute_us`` spent in the driver's read (GET P, the replies and the
        bookkeeping, waiting excluded)."""
        self.decide_us = array("d")
        """Per cycle, us: the part of ``compute_us`` spent deciding the torque (observer, compensator,
        controller, limits). What is left of ``compute_us`` is the torque frame's clamp and send."""
        self.rtt_us = array("d")
        """GET P -> fourth fresh reply per cycle, us (NaN when the set was incomplete)."""
        self.release_ns = array("q")
        """The cycle's scheduled release, ns (``time.monotonic_ns``); a gap of more than one period between
        consecutive entries is the releases skipped there."""
        self.resize_rings(0)
        self.held_cycles = 0
        """Cycles whose reading was incomplete (a missing or stale puck): observer held, last torque sent."""
        self.late_cycles = 0
        """Cycles released late: skipped releases, or a wake-up later than ``LATE_FRACTION`` of a period."""
        self._t_cycle = 0.0
        """This cycle's time, s: the loop's wake-up (``time.monotonic``) when running, else cycle x period
        (lock-step). The observer, the controllers and the reference advance by its differences."""
        self._t_wake = 0.0
        self._t_fresh = 0.0
        """``_t_cycle`` of the last complete reading."""
        self._t_irregular = -math.inf
        """``_t_cycle`` of the last held or late cycle (telemetry: what the estimate went through)."""
        self._dt_used = self.dt
        self._max_gap = (config.loop.hold_cycles + 2) * self.dt
        self._seed_observer = True
        """Restart the observer at the next complete reading (after start-up: it has never seen the arm)."""
        self.overruns = 0
        self.clamped_cycles = 0
        self._hold = 0
        self._t_active = 0.0
        self._ref: LoopingReference | None = None
        self._last_ref = CartesianRef((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
        self._startup_retry_at = 0.0
        self._last_reading: JointReading | None = None
        self._s: Vec2 = (0.0, 0.0)
        self._i_e: Vec2 = (0.0, 0.0)
        self._prev_xd_hat: Vec2 = (0.0, 0.0)
        self._last_period_err = 0.0
        self._last_release_ns = 0
        self._last_compute = 0.0
        self.warnings: list[str] = []

    def _configured_observer(self) -> Any:
        from wamrt.estimation.factory import make_observer

        return make_observer(self.cfg.daemon.observer, self.model, dict(self.cfg.observer), self.rate_hz)

    # -- operator requests (any thread) ----------------------------------------------------------------

    def _submit(self, kind: str, value: Any, timeout: float = 0.5) -> dict[str, Any]:
        req = _Request(kind, value, threading.Event())
        with self._req_lock:
            if self._loop_thread is None or not self._loop_thread.is_alive():
                # No loop thread (lock-step use, tests): apply now.
                self._apply_request(req)
            else:
                if len(self._requests) >= 16:
                    raise RequestRejectedError("too many requests pending; try again")
                self._requests.append(req)
        if not req.done.wait(timeout):
            raise RequestRejectedError(f"{kind}: the loop did not apply the request within {timeout} s")
        if req.error is not None:
            raise RequestRejectedError(req.error)
        assert req.result is not None
        return req.result

    def set_controller(self, name: object) -> dict[str, Any]:
        """Switch the controller at the next cycle boundary (bumpless). Raises RequestRejectedError."""
        if not isinstance(name, str) or name not in CONTROLLER_NAMES:
            raise RequestRejectedError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
        return self._submit("controller", name)

    def set_impedance(self, request: dict[str, Any]) -> dict[str, Any]:
        """Validate and set new impedance targets (ramped). Raises RequestRejectedError."""
        if not isinstance(request, dict):
            raise RequestRejectedError("impedance request must be an object with M_d, B_d and/or K_d")
        try:
            target = validate_request(request, self.ramp.target, self.bounds)
        except ImpedanceRequestError as e:
            raise RequestRejectedError(str(e)) from e
        return self._submit("impedance", target)

    def reset_fault(self) -> dict[str, Any]:
        """Clear a fault (the arm stays idle until the operator activates it). Raises RequestRejectedError."""
        return self._submit("reset", None)

    def _apply_request(self, req: _Request) -> None:
        """At a cycle boundary, in the loop thread (or synchronously when no loop runs)."""
        try:
            if req.kind == "controller":
                if self.mode == "fault":
                    raise RequestRejectedError(f"fault active ({self.fault}): reset the fault first")
                name = req.value
                if name != self.controller_name:
                    self.controller_name = name
                    if self._moving and name in TRACKING_NAMES:
                        pass  # it takes over from the joint-space move when the move ends
                    else:
                        self._moving = False
                        self._tell_observer(False)
                        self.pipeline.switch(self._controllers[name])
                    self._event("controller", {"controller": name})
                req.result = {"controller": name}
            elif req.kind == "impedance":
                if self.mode == "fault":
                    raise RequestRejectedError(f"fault active ({self.fault}): reset the fault first")
                self.ramp.set_target(req.value)
                if self.mode != "active":
                    self.ramp.snap()
                self._event("params", {"impedance_target": _imp_table(req.value)})
                req.result = {
                    "target": _imp_table(self.ramp.target),
                    "effective": _imp_table(self.ramp.effective),
                }
            elif req.kind == "reset":
                if self.mode != "fault":
                    raise RequestRejectedError(f"no fault to reset (mode {self.mode})")
                self.fault = ""
                self._hold = 0  # the lost-reply count of the fault just cleared must not fault again
                # A lost link is re-initialised (start-up again); otherwise the arm stays idle.
                self._set_mode("disconnected" if self._link_lost() else "idle")
                self._startup_retry_at = 0.0
                req.result = {"mode": self.mode}
            else:
                raise RequestRejectedError(f"unknown request {req.kind!r}")
            self._snapshot_due = True
        except RequestRejectedError as e:
            req.error = str(e)
        finally:
            req.done.set()

    def _link_lost(self) -> bool:
        r = self._last_reading
        return self.link is None or r is None or r.link is LinkState.SILENT or r.safety_mode is None

    # -- events and faults ------------------------------------------------------------------------------

    def _event(self, kind: str, detail: dict[str, Any]) -> None:
        self.events.put({"t": self._clock(), "kind": kind, "detail": detail})

    def _set_mode(self, mode: str) -> None:
        if mode != self.mode:
            old = self.mode
            self.mode = mode
            self._event("mode", {"from": old, "to": mode})

    def _fault(self, reason: str) -> None:
        if self.mode == "fault":
            if reason == "estop" and "estop" not in self.fault:
                # An E-stop learnt after the fault it caused (the pendant's PEN fault can arrive before the
                # safety MODE): the operator must see it, since a reset cannot succeed until it is released.
                self.fault = f"{self.fault}; estop"
                self._event("fault", {"reason": self.fault})
                log.warning("fault: %s", self.fault)
            return
        self.fault = reason
        self.fault_at = self._clock()
        self._set_mode("fault")
        self._event("fault", {"reason": reason})
        log.warning("fault: %s", reason)
        self.pipeline.deactivate()
        self.pipeline.hold((0.0, 0.0))
        if self.link is not None:
            try:
                self.link.set_idle()
            except Exception as e:  # the bus may be the thing that failed
                log.warning("could not set the pucks idle: %s", e)

    # -- the loop -----------------------------------------------------------------------------------------

    def start(self) -> None:
        self._stop.clear()
        self._loop_thread = threading.Thread(target=self.run, name="wamrt-loop", daemon=True)
        self._loop_thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._loop_thread is not None:
            self._loop_thread.join(timeout=3.0)

    def run(self) -> None:
        """The fixed-rate loop (call in its own thread; applies real-time settings when permitted)."""
        from wamrt.rt.realtime import apply_realtime, hold_cpu_latency, set_gil_switch_interval

        lc = self.cfg.loop
        self.warnings = apply_realtime(lc.priority, lc.cpu)
        set_gil_switch_interval(1e-4)
        w = hold_cpu_latency(0)
        if w is not None:
            self.warnings.append(w)
        for w in self.warnings:
            log.warning("%s", w)
        clock = FixedRateClock(self.rate_hz, lc.spin_us)
        late_us = LATE_FRACTION * self.dt * 1e6
        while not self._stop.is_set():
            if self.mode == "disconnected":
                self.try_startup()
                clock.restart()
                if self.mode == "disconnected":
                    self._stop.wait(0.05)
                    self._publish_idle_snapshot()
                    continue
                # Everything allocated so far (modules, models, the bus) lives for the whole run: out of the
                # collector's reach, so that a full collection in the loop only walks what the loop
                # allocates.
                gc.collect()
                gc.freeze()
                # No automatic collections while the loop runs: a full collection stalls every thread for
                # tens of milliseconds (seen as a lost heartbeat ~100 s into a run). What the loop allocates
                # is acyclic tuples freed by reference counting; resident memory is watched by
                # `wamrt bench --soak`.
                gc.disable()
            rel = clock.wait(self.link)
            self._last_period_err = (rel.wake_ns - rel.release_ns) / 1000.0
            self._last_release_ns = rel.release_ns
            self._t_wake = rel.wake_ns * 1e-9
            if rel.missed or self._last_period_err > late_us:
                self.overruns += rel.missed
                self.late_cycles += 1
                self._t_irregular = self._t_wake
            self.step()

    def try_startup(self) -> None:
        """Start the bus session (the host driver's start-up) if the retry time has come; the mode becomes
        idle on success. ``run`` calls it while disconnected; a lock-step caller calls it itself."""
        now = self._clock()
        if now < self._startup_retry_at:
            return
        self._startup_retry_at = now + 1.0
        try:
            if self.link is None:
                self.link = self._link_factory()
            self.link.startup()
        except Exception as e:
            self._event("bus", {"startup_failed": str(e)})
            log.info("start-up failed: %s", e)
            return
        self._last_reading = None
        self._seed_observer = True
        self._hold = 0
        self._set_mode("idle")
        self._event("bus", {"startup": "ok"})

    def step(self) -> None:
        """One cycle: read, decide, compute, send, record (also usable lock-step, without ``run``)."""
        c0 = time.perf_counter()
        link = self.link
        if link is None:
            return
        self.cycle += 1
        self._t_cycle = self._t_wake if self._t_wake > 0.0 else self.cycle * self.dt
        while self._requests:
            self._apply_request(self._requests.popleft())
        if self.mode == "disconnected":  # a reset of a lost link: the loop re-initialises it first
            return
        reading = link.read()
        c1 = time.perf_counter()
        self._last_reading = reading
        tau = self._decide(reading)
        c2 = time.perf_counter()
        limit = self._torque_limit
        clamped = (max(-limit[0], min(limit[0], tau[0])), max(-limit[1], min(limit[1], tau[1])))
        if clamped != tau:
            self.clamped_cycles += 1
        link.send_torques(clamped)
        self.pipeline.hold(clamped)
        # Compute time: the whole cycle (driver work included) minus the time blocked waiting for replies.
        self._last_compute = (time.perf_counter() - c0 - reading.wait_s) * 1e6
        i = self._ring_i & (self._ring_n - 1)
        self.period_err_us[i] = self._last_period_err
        self.compute_us[i] = self._last_compute
        self.read_us[i] = (c1 - c0 - reading.wait_s) * 1e6
        self.decide_us[i] = (c2 - c1) * 1e6
        self.rtt_us[i] = reading.rtt_s * 1e6
        self.release_ns[i] = self._last_release_ns
        self._ring_i += 1
        if self._snapshot_due or self.cycle % self._decim == 0:
            self._snapshot_due = False
            self._snapshot(reading)

    def _decide(self, reading: JointReading) -> Vec2:
        """The torque to send this cycle, and all mode transitions."""
        for ev in reading.events:
            if ev.kind is EventKind.ESTOP:
                self._fault("estop")
            elif ev.kind is EventKind.SAFETY_FAULT:
                self._fault(f"safety puck fault: {ev.value}")
            elif ev.kind is EventKind.REPLIES_LOST and self.mode != "fault":
                self._fault(f"no position replies for {ev.value} cycles")
        if reading.estop and self.mode not in ("fault", "disconnected"):
            self._fault("estop")
        if self.mode == "fault":
            return (0.0, 0.0)
        if reading.fresh != 0xF:
            # Missing or stale pucks (PARTIAL: a stale motor of the J2/J3 pair makes J2 wrong) are a missing
            # measurement: the observer is not fed, the last command is held, and too many in a row fault.
            self._hold += 1
            self.held_cycles += 1
            self._t_irregular = self._t_cycle
            if self._hold > self._hold_limit:
                self._fault(f"no complete position reply for {self._hold} cycles")
                return (0.0, 0.0)
            return self.pipeline.tau  # hold the last command
        self._hold = 0
        q = reading.q_planar
        # The period actually elapsed since the last complete reading (held cycles and skipped releases
        # included), bounded so that a long gap does not become one huge step.
        gap = self._t_cycle - self._t_fresh
        obs_dt = gap if 0.0 < gap < self._max_gap else self.dt
        self._t_fresh = self._t_cycle
        self._dt_used = obs_dt
        active = reading.safety_mode == SafetyMode.ACTIVE
        if not active:
            # Idle: the motor pucks ignore the torque (braked), so a model driven by the commanded torque
            # would read the brake as an external force. The observer restarts when the arm is activated.
            if self.mode == "active":
                self._ref = None
            self.pipeline.reset(q)
            self.pipeline.last_est = ObserverOutput((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), q)
            self._seed_observer = True
            self._set_mode("idle")
            self.ramp.snap()
            # The pucks ignore torques while idle; the one they hold when the operator activates the arm is
            # the last sent: the torque that holds it up (as libbarrett keeps gravity compensation running),
            # so the arm does not drop until the daemon learns of the activation (the next safety poll).
            return gravity_torque(self.model, q)
        if self._seed_observer or self.mode != "active":
            # Activation: the observer starts at rest at the measured pose (where the brake held the arm),
            # and the controller acts at once, without the switch's blend: the pucks were holding the last
            # torque sent while idle (gravity), and a blend from it would delay the friction compensation
            # that breaks the arm free (every tracking controller starts at about that torque).
            self._seed_observer = False
            self.pipeline.reset(q)
            self.pipeline.start_from(gravity_torque(self.model, q))
        est, terms = self.pipeline.estimate(q, obs_dt)
        if self.mode != "active":
            self._set_mode("active")
            self._t_active = self._t_cycle
            self._ref = self._make_reference(q)
            self._moving = False
            self._tell_observer(False)
            self.pipeline.switch(self._controllers[self.controller_name])
        t = self._t_cycle - self._t_active
        self._q = q
        self._qd_hat = est.qd_hat
        ref = self._reference(t, terms.x)
        xd_hat = la.matvec(terms.J, est.qd_hat)
        imp = self.ramp.update(obs_dt, la.sub(terms.x, ref.x), la.sub(xd_hat, ref.xd))
        # Safety limits on the estimates.
        vl = self._velocity_limit
        if abs(est.qd_hat[0]) > vl[0] or abs(est.qd_hat[1]) > vl[1]:
            self._fault(f"joint velocity limit exceeded: {est.qd_hat[0]:.2f}, {est.qd_hat[1]:.2f} rad/s")
            return (0.0, 0.0)
        wx, wz = self._workspace_x, self._workspace_z
        if not (wx[0] <= terms.x[0] <= wx[1] and wz[0] <= terms.x[1] <= wz[1]):
            self._fault(f"workspace limit: tool at ({terms.x[0]:.3f}, {terms.x[1]:.3f}) m")
            return (0.0, 0.0)
        try:
            tau = self.pipeline.control(t, obs_dt, q, est, terms, ref, imp)
        except Exception as e:
            log.exception("controller %s failed", self.controller_name)
            self._event("controller", {"failed": self.controller_name, "error": str(e)})
            if self.controller_name != "gravity":
                self.pipeline.switch(self._controllers["gravity"])
                self.controller_name = "gravity"
                self._moving = False
                self._tell_observer(False)
                tau = self.pipeline.control(t, obs_dt, q, est, terms, ref, imp)
            else:
                self._fault(f"controller failed: {e}")
                return (0.0, 0.0)
        if not (math.isfinite(tau[0]) and math.isfinite(tau[1])) or not (
            math.isfinite(est.f_ext_hat[0]) and math.isfinite(est.f_ext_hat[1])
        ):
            self._fault("non-finite value in the loop")
            return (0.0, 0.0)
        xdd_hat = la.scale(1.0 / obs_dt, la.sub(xd_hat, self._prev_xd_hat))
        self._prev_xd_hat = xd_hat
        self._i_e = impedance_error(imp, terms.x, xd_hat, xdd_hat, ref.x, ref.xd, ref.xdd, est.f_ext_hat)
        s = getattr(self.pipeline.controller, "s", None)
        self._s = s if isinstance(s, tuple) else (0.0, 0.0)
        return tau

    @property
    def reference(self) -> CartesianRef:
        """The reference of the last cycle (world x-z; m, m/s, m/s^2)."""
        return self._last_ref

    def _tell_observer(self, free_motion: bool) -> None:
        """Whether the arm is known to be in free space (a joint-space move, and a task's first moments
        from rest after one): an observer with that notion (``HosmObserver.free_motion``) then splits the
        friction of a held joint exactly."""
        if not free_motion:
            self._start_free_at = -1.0
        self.pipeline.free_start = free_motion and self._start_free_at >= 0.0
        obs = self.pipeline.observer
        if hasattr(obs, "free_motion"):
            obs.free_motion = free_motion

    def _make_reference(self, q_now: Vec2) -> LoopingReference | None:
        if self.cfg.daemon.reference == "paper-loop":
            return LoopingReference(self.model, q_now)
        return None

    def _reference(self, t: float, x_now: Vec2) -> CartesianRef:
        """The reference at t s since activation; runs the joint-space move during joint segments."""
        if self._ref is None:
            self.phase = "hold"
            if self._last_ref.x == (0.0, 0.0) or self.mode != "active":
                self._last_ref = CartesianRef(x_now, (0.0, 0.0), (0.0, 0.0))
            return self._last_ref
        sample = self._ref.sample(t, self._q)
        self.phase = sample.phase
        move = sample.joint is not None and self.controller_name in TRACKING_NAMES
        if move:
            self._mover.target = sample.joint
        if move != self._moving:
            self._moving = move
            if move:
                self.pipeline.switch(self._mover)
            else:
                # The move ended at rest in free space: the task starts as the lock-step experiment does,
                # the observer restarted at the measured state (no disturbance) and the controller taking
                # over at once (both laws give the holding torque there; a blend would overlap the task's
                # first acceleration).
                self.pipeline.observer.reset(self._q, self._qd_hat)
                self.pipeline.switch(self._controllers[self.controller_name], blend=False)
            # Free space either way: the move's, and a task's start until the arm has moved (a joint
            # creeping out of stiction is held by friction, not by the environment, and an estimate that
            # called it a force, 3.8 N for 0.15 s at every start, measured, would have the impedance law
            # comply with it).
            self._start_free_at = -1.0 if move else t
            self._tell_observer(True)
        elif self._start_free_at >= 0.0:
            held = getattr(self.pipeline.observer, "held", _NOT_HELD)
            since = t - self._start_free_at
            if since >= START_FREE_S[1] or (since >= START_FREE_S[0] and not (held[0] or held[1])):
                self._tell_observer(False)
        self._last_ref = sample.ref
        return sample.ref

    # -- telemetry ----------------------------------------------------------------------------------------

    def _snapshot(self, reading: JointReading) -> None:
        self.seq += 1
        p = self.pipeline
        obs = p.observer
        est = p.last_est
        est_qd = est.qd_hat if est is not None else (0.0, 0.0)
        est_f = est.f_ext_hat if est is not None else (0.0, 0.0)
        q = reading.q_planar
        x = forward_kinematics(self.model, q)
        xd_hat = la.matvec(jacobian(self.model, q), est_qd)
        tank = self.ramp.tank.energy_j if self.ramp.tank is not None else float("nan")
        ref = self._last_ref
        self.telemetry.put(
            Snapshot(
                t=self._clock(),
                seq=self.seq,
                mode=self.mode,
                controller=self.controller_name,
                q=q,
                qd_hat=est_qd,
                tau=p.tau,
                x=x,
                x_d=ref.x,
                xd_hat=xd_hat,
                f_hat=est_f,
                i_e=self._i_e,
                s=self._s,
                gains=obs.gains() if self.seq % 10 == 0 else {},
                imp_effective=self.ramp.effective,
                imp_target=self.ramp.target,
                tank_j=tank,
                period_error_us=self._last_period_err,
                compute_us=self._last_compute,
                overruns=self.overruns,
                fault=self.fault,
                t_cycle=self._t_cycle,
                phase=self.phase if self.mode == "active" else "hold",
                xd_d=ref.xd,
                xdd_d=ref.xdd,
                held=getattr(obs, "held", _NOT_HELD),
                held_cycles=self.held_cycles,
                late_cycles=self.late_cycles,
                t_irregular=self._t_irregular,
            )
        )

    def _publish_idle_snapshot(self) -> None:
        self.seq += 1
        z = (0.0, 0.0)
        self.telemetry.put(
            Snapshot(
                t=self._clock(),
                seq=self.seq,
                controller=self.controller_name,
                mode=self.mode,
                fault=self.fault,
                t_cycle=self._t_cycle,
                phase="hold",
                q=z,
                qd_hat=z,
                tau=z,
                x=z,
                x_d=z,
                xd_hat=z,
                f_hat=z,
                i_e=z,
                s=z,
                xd_d=z,
                xdd_d=z,
                held=_NOT_HELD,
                gains={},
                imp_effective=self.ramp.effective,
                imp_target=self.ramp.target,
                tank_j=float("nan"),
                compute_us=0.0,
                overruns=self.overruns,
                period_error_us=0.0,
                held_cycles=self.held_cycles,
                late_cycles=self.late_cycles,
                t_irregular=self._t_irregular,
            )
        )

    @property
    def timing_recorded(self) -> int:
        """Cycles recorded in the timing rings since they were sized; the rings hold the last
        :attr:`timing_capacity`, cycle ``i`` at index ``i & (timing_capacity - 1)``."""
        return self._ring_i

    @property
    def timing_capacity(self) -> int:
        """Records each timing ring holds (a power of two)."""
        return self._ring_n

    @property
    def telemetry_decimation(self) -> int:
        """A state sample every this many cycles."""
        return self._decim

    def set_telemetry_decimation(self, every: int) -> None:
        """Publish a state sample every ``every`` cycles (>= 1; benches switch telemetry on and off)."""
        self._decim = max(1, int(every))

    def seed_observer(self, q: Vec2) -> None:
        """Restart the observer at rest at ``q`` (rad) now, instead of at the next complete reading (a
        lock-step harness that places the arm knows its pose)."""
        self.pipeline.reset(q)
        self._seed_observer = False

    def resize_rings(self, cycles: int) -> None:
        """Record at least ``cycles`` cycles of timing (power of two; before ``start``, e.g. for a bench)."""
        n = 1 << max(14, int(cycles).bit_length())
        self._ring_n = n
        self.period_err_us = array("d", [0.0] * n)
        self.compute_us = array("d", [0.0] * n)
        self.read_us = array("d", [0.0] * n)
        self.decide_us = array("d", [0.0] * n)
        self.rtt_us = array("d", [0.0] * n)
        self.release_ns = array("q", [0] * n)
        self._ring_i = 0

    def status(self) -> dict[str, Any]:
        """What ``rpc/get`` answers."""
        return {
            "mode": self.mode,
            "fault": self.fault,
            "controller": self.controller_name,
            "controllers": list(CONTROLLER_NAMES),
            "impedance": {
                "target": _imp_table(self.ramp.target),
                "effective": _imp_table(self.ramp.effective),
            },
            "impedance_bounds": {
                "M_d": [self.bounds.M_d_min, self.bounds.M_d_max],
                "B_d": [0.0, self.bounds.B_d_max],
                "K_d": [0.0, self.bounds.K_d_max],
            },
            "limits": {
                "torque": list(self.cfg.safety.torque_limit),
                "velocity": list(self.cfg.safety.velocity_limit),
                "workspace_x": list(self.cfg.safety.workspace_x),
                "workspace_z": list(self.cfg.safety.workspace_z),
            },
            "observer": {"kind": self.cfg.daemon.observer, "gains": self.pipeline.observer.gains()},
            "rate_hz": self.rate_hz,
            "energy_tank": self.ramp.tank is not None,
        }


def _imp_table(p: ImpedanceParams) -> dict[str, list[list[float]]]:
    return {
        "M_d": [[p.M_d[0], p.M_d[1]], [p.M_d[2], p.M_d[3]]],
        "B_d": [[p.B_d[0], p.B_d[1]], [p.B_d[2], p.B_d[3]]],
        "K_d": [[p.K_d[0], p.K_d[1]], [p.K_d[2], p.K_d[3]]],
    }
