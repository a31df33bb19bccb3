"""The control daemon: one arm's :class:`~wamrt.rt.cycle.Cycle` run at a fixed rate, the bus session, the
operator's commands and what the loop records.

Threads:
- the loop thread (``run``): waits for each absolute release, runs one cycle, records its timing. It never
  blocks on anything but the bus deadline and never formats JSON or talks Zenoh;
- callers (RPC handlers, tests) use the request methods, which validate, hand a typed command
  (``wamrt.rt.commands``) to the loop and wait until the loop has applied it at a cycle boundary;
- telemetry leaves through a bounded drop-oldest queue (``telemetry``) read by another thread.

Modes (``wamrt.wire.modes.Mode``, kept by the supervisor): ``disconnected`` until the bus session is up
(retried once a second), ``idle``, ``active``, ``fault`` (zero torque, motor pucks idle, until
``reset_fault``). What a cycle does in each: ``wamrt.rt.cycle``.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from wamrt.config import ProcessConfig
from wamrt.control.base import TorqueCompensator
from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.control.impedance_tuning import validate_request
from wamrt.estimation.base import Observer
from wamrt.impedance_rules import ImpedanceRuleError
from wamrt.model.model import PlanarWamModel
from wamrt.protocol.host_driver import HostDriver, LinkState
from wamrt.rt import commands as cmd
from wamrt.rt.build import build_cycle
from wamrt.rt.commands import Pending, RequestRejectedError
from wamrt.rt.handoff import DropOldestQueue
from wamrt.rt.recorder import LoopCounters, SnapshotSink, TimingRings, snapshot
from wamrt.rt.scheduler import FixedRateClock
from wamrt.trajectory_settings import TrajectorySettings
from wamrt.wire.modes import Mode

log = logging.getLogger(__name__)

LATE_FRACTION = 0.25
"""A cycle whose wake-up comes later than this fraction of a period after its release counts as late."""
MAX_PENDING = 16


class ControlDaemon:
    """One arm's control loop. ``driver_factory`` opens the bus session's driver (called at start-up)."""

    def __init__(
        self,
        config: ProcessConfig,
        driver_factory: Callable[[], HostDriver],
        model: PlanarWamModel,
        compensator: TorqueCompensator | None = None,
        observer: Observer | None = None,
        clock: Callable[[], float] = time.monotonic,
        trajectory: TrajectorySettings | None = None,
        approach: bool = True,
    ) -> None:
        self.cfg = config
        self.rate_hz = config.loop.rate_hz
        self.dt = 1.0 / self.rate_hz
        self.model = model
        self._driver_factory = driver_factory
        self.driver: HostDriver | None = None
        """The arm's host driver once the bus session is up."""
        self._clock = clock
        self.events: DropOldestQueue[dict[str, Any]] = DropOldestQueue(256)
        self.telemetry: SnapshotSink = DropOldestQueue(256)
        self.cycle = build_cycle(
            config, model, None, compensator, observer, self._event, trajectory, approach
        )
        self.supervisor = self.cycle.supervisor
        self.rings = TimingRings()
        self.counters = LoopCounters()
        self.bounds = config.impedance_limits.bounds()
        self.cycles = 0
        """Cycles run since start."""
        self.seq = 0
        self._decim = max(1, round(self.rate_hz / config.telemetry.rate_hz))
        self._snapshot_due = False
        """A command was applied this cycle: publish its effect now, not at the next decimated sample."""
        self._requests: collections.deque[Pending] = collections.deque()
        self._req_lock = threading.Lock()
        self._stop = threading.Event()
        self._loop_thread: threading.Thread | None = None
        self._t_wake = 0.0
        self._startup_retry_at = 0.0
        self.warnings: list[str] = []

    # -- what the daemon is doing (read from any thread) ----------------------------------------------------

    @property
    def mode(self) -> Mode:
        return self.supervisor.mode

    @property
    def fault(self) -> str:
        """The latched fault's reason ("" when none)."""
        return self.supervisor.reason

    @property
    def fault_at(self) -> float:
        """When the current (or last) fault was raised, s on the cycle's clock; 0 before the first."""
        f = self.supervisor.fault
        return f.t if f is not None else 0.0

    @property
    def controller_name(self) -> str:
        return self.cycle.manager.selected

    # -- operator requests (any thread) ---------------------------------------------------------------------

    def _submit(self, command: cmd.Command, timeout: float = 0.5) -> dict[str, Any]:
        req = Pending(command)
        with self._req_lock:
            if self._loop_thread is None or not self._loop_thread.is_alive():
                self._apply(req)  # no loop thread (lock-step use, tests): apply now
            else:
                if len(self._requests) >= MAX_PENDING:
                    raise RequestRejectedError("too many requests pending; try again")
                self._requests.append(req)
        name = type(command).__name__
        if not req.done.wait(timeout):
            raise RequestRejectedError(f"{name}: the loop did not apply the request within {timeout} s")
        if req.error is not None:
            raise RequestRejectedError(req.error)
        assert req.result is not None
        return req.result

    def set_controller(self, name: object) -> dict[str, Any]:
        """Switch the controller at the next cycle boundary (bumpless). Raises RequestRejectedError."""
        if not isinstance(name, str) or name not in CONTROLLER_NAMES:
            raise RequestRejectedError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
        return self._submit(cmd.SetController(name))

    def set_impedance(self, request: object) -> dict[str, Any]:
        """Validate and set new impedance targets (ramped). Raises RequestRejectedError."""
        if not isinstance(request, dict):
            raise RequestRejectedError("impedance request must be an object with M_d, B_d and/or K_d")
        try:
            target = validate_request(request, self.cycle.ramp.target, self.bounds)
        except ImpedanceRuleError as e:
            raise RequestRejectedError(str(e)) from e
        return self._submit(cmd.SetImpedance(target))

    def reset_fault(self) -> dict[str, Any]:
        """Clear a fault (the arm stays idle until it is activated). Raises RequestRejectedError."""
        return self._submit(cmd.ResetFault())

    def estop(self) -> dict[str, Any]:
        """Host E-stop: zero torque this cycle, the safety puck to E-stop (released on its pendant)."""
        return self._submit(cmd.EStop())

    def idle(self) -> dict[str, Any]:
        """Stop the controller (holding torque) and ask the safety puck to go idle."""
        return self._submit(cmd.Idle())

    def activate(self) -> dict[str, Any]:
        """Resume the controller (the safety puck active), or ask the safety puck to activate."""
        return self._submit(cmd.Activate())

    def move_to(self, q: object, speed: object) -> dict[str, Any]:
        """A joint-space move to q (rad) at ``speed`` (rad/s), then its hold in position control, from the
        next cycle (``wamrt calibrate``). Raises RequestRejectedError."""
        return self._submit(cmd.move_request(q, speed, self.cfg, self.cycle))

    def resume_task(self) -> dict[str, Any]:
        """End an operator's pose (``move_to``): the task starts again from there."""
        return self._submit(cmd.ResumeTask())

    def _apply(self, req: Pending) -> None:
        """At a cycle boundary, in the loop thread (or synchronously when no loop runs)."""
        try:
            req.result = cmd.execute(req.command, self.cycle, self.driver, self._link_lost(), self._event)
            if self.mode is Mode.DISCONNECTED:
                self._startup_retry_at = 0.0  # a reset of a lost link: start the bus session again now
            self._snapshot_due = True
        except RequestRejectedError as e:
            req.error = str(e)
        except OSError as e:  # the bus; what the daemon itself does (an E-stop's zero torque) is done
            req.error = f"the bus refused the request: {e}"
        finally:
            req.done.set()

    def _link_lost(self) -> bool:
        r = self.cycle.reading
        return self.driver is None or r is None or r.link is LinkState.SILENT or r.safety_mode is None

    def _event(self, kind: str, detail: dict[str, Any]) -> None:
        self.events.put({"t": self._clock(), "kind": kind, "detail": detail})

    # -- the loop -------------------------------------------------------------------------------------------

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
        from wamrt.rt.realtime import freeze_heap, prepare_loop_thread

        lc = self.cfg.loop
        self.warnings = prepare_loop_thread(lc.priority, lc.cpu)
        for w in self.warnings:
            log.warning("%s", w)
        clock = FixedRateClock(self.rate_hz, lc.spin_us)
        late_us = LATE_FRACTION * self.dt * 1e6
        k = self.counters
        while not self._stop.is_set():
            if self.mode is Mode.DISCONNECTED:
                self.try_startup()
                clock.restart()
                if self.mode is Mode.DISCONNECTED:
                    self._stop.wait(0.05)
                    self._publish()
                    continue
                freeze_heap()
            rel = clock.wait(self.driver)
            k.period_err_us = (rel.wake_ns - rel.release_ns) / 1000.0
            self._t_wake = rel.wake_ns * 1e-9
            if rel.missed or k.period_err_us > late_us:
                k.overruns += rel.missed
                k.late_cycles += 1
                k.t_late = self._t_wake
            self.step(rel.release_ns)

    def attach(self, driver: HostDriver) -> None:
        """The bus session is up on ``driver``: idle until the safety puck is active."""
        self.driver = driver
        self.cycle.driver = driver
        self.cycle.reading = None
        self.supervisor.connected()

    def try_startup(self) -> None:
        """Start the bus session if the retry time has come (``run`` calls it while disconnected)."""
        now = self._clock()
        if now < self._startup_retry_at:
            return
        self._startup_retry_at = now + 1.0
        try:
            driver = self.driver if self.driver is not None else self._driver_factory()
            self.driver = driver
            driver.startup()
        except Exception as e:
            self._event("bus", {"startup_failed": str(e)})
            log.info("start-up failed: %s", e)
            return
        self.attach(driver)
        self._event("bus", {"startup": "ok"})

    def step(self, release_ns: int = 0) -> None:
        """One cycle: the operator's commands, then the cycle (also lock-step, without ``run``)."""
        c0 = time.perf_counter()
        if self.driver is None:
            return
        self.cycles += 1
        t = self._t_wake if self._t_wake > 0.0 else self.cycles * self.dt
        while self._requests:
            self._apply(self._requests.popleft())
        if self.mode is Mode.DISCONNECTED:  # a reset of a lost link: the loop re-initialises it first
            return
        self.cycle.step(t)
        self.rings.record_cycle(c0, self.cycle, self.counters, release_ns)
        if self._snapshot_due or self.cycles % self._decim == 0:
            self._snapshot_due = False
            self._publish()

    def _publish(self) -> None:
        self.seq += 1
        ramp = self.cycle.ramp
        gains = self.cycle.estimator.observer.gains() if self.seq % 10 == 0 else {}
        tank = ramp.tank.energy_j if ramp.tank is not None else math.nan
        self.telemetry.put(
            snapshot(self.cycle, self.seq, self._clock(), self.counters, gains, ramp.target, tank)
        )

    def set_telemetry_decimation(self, every: int) -> None:
        """Publish a state sample every ``every`` cycles (>= 1; benches switch telemetry on and off)."""
        self._decim = max(1, int(every))

    def status(self) -> dict[str, Any]:
        """What ``rpc/get`` answers."""
        return cmd.status(self.cycle, self.cfg, self.driver, self.bounds)
