"""The emulator process: the PyBullet arm behind the five emulated pucks, answering on a CAN bus in real
time (``wamrt emulator``, ``python -m sim_backend``: :mod:`sim_backend.cli`).

Physics advances by whole steps to follow the wall clock; the pucks answer frames as they arrive. The
pendant is driven by ``press()`` (and, when Zenoh is available, by the ``sim/rpc/pendant`` queryable).
Ground truth is offered through ``truth()`` only (published as ``wam/<arm>/sim/truth``), never on the bus.
"""

from __future__ import annotations

import collections
import gc
import logging
import threading
import time
from dataclasses import dataclass

from sim_backend.drivers import world_config
from sim_backend.pucks.emulated_arm import LIVE_PACING, NO_PACING, ArmVariant, EmulatedArm
from sim_backend.reply_timing import ReplyTiming
from sim_backend.world import ArmWorld, Truth
from wamrt.api.truth_ring import CYCLE, TICK, TruthRing
from wamrt.config import Scenario
from wamrt.protocol.bus import FramePort, open_bus, resolve_interface
from wamrt.protocol.bus_log import BusLog, channel_name
from wamrt.protocol.host_driver import HOME
from wamrt.protocol.properties import SafetyMode

log = logging.getLogger(__name__)

LATEST_MAX_AGE_S = 0.005
"""Without position requests the answering thread records the truth at a tick this often (s), for
``truth()``'s readers (the API's ``sim/truth`` at 100 Hz)."""
CATCH_UP_STEPS = 3
"""At most this many physics steps per tick: after a stall the world catches up over several ticks, each
short enough to stay out of the next position request's way (a stall of 10 ms once became one 10-step tick
that held the next answer up)."""
MAX_DEBT_S = 0.05
"""Wall-clock time behind the world beyond which it is not caught up (s)."""
CYCLE_RECORDS = 4096
"""Ground-truth records kept for ``sim/cycles`` (8 s at 500 Hz)."""
HOME_PLANAR = (HOME[1], HOME[3])
"""libbarrett's home pose (rad) of the planar joints (WAM J2, J4)."""


@dataclass(frozen=True, slots=True)
class EmulatorOptions:
    interface: str = "auto"
    channel: str | None = None
    port: int | None = None
    multicast_scope: str = "host"
    """udp_multicast: host (loopback) | network; the same as the daemon's ``[bus] multicast_scope``."""
    tick_s: float = 0.001
    """How often physics and the safety puck's timers advance, s."""
    priority: int = 0
    """SCHED_FIFO priority of the thread answering the bus (0: none); the process's other threads (Zenoh,
    the API's publisher) stay ordinary threads that the answering thread preempts."""
    cpu: int = -1
    """Pin the answering thread to this CPU (-1: no affinity)."""
    drop_probability: float = 0.0
    bus_log: str | None = None
    """Write every frame sent and received to this file (python-can's loggers; ``.log``: candump's
    format)."""
    reply_log: str | None = None
    """Record each GET P's arrival, read and answer, and what the emulator did meanwhile, and write them to
    this ``.npz`` file on stop (:mod:`sim_backend.reply_timing`; ``wamrt bench --target replies``)."""


class EmulatorNode:
    """One emulated WAM on one bus."""

    def __init__(self, scenario: Scenario, options: EmulatorOptions | None = None) -> None:
        self.scenario = scenario
        self.options = opts = options or EmulatorOptions()
        self.world = ArmWorld(world_config(scenario.emulator))
        # A WAM is powered up resting at its home pose, where the host zeroes it (start-up step 5); the
        # scenario's start pose is where the daemon's reference then takes it.
        self.world.reset(HOME_PLANAR)
        self.bus_log = (
            BusLog(opts.bus_log, channel_name(resolve_interface(opts.interface), opts.channel))
            if opts.bus_log
            else None
        )
        try:
            self._bus = open_bus(opts.interface, opts.channel, opts.port, opts.multicast_scope)
        except BaseException:
            if self.bus_log is not None:
                self.bus_log.close()
            raise
        self.port = FramePort(self._bus)
        self.port.bus_log = self.bus_log
        self.timing: ReplyTiming | None = None
        """The reply-timing rings (``reply_log``), None when not recording."""
        em = scenario.emulator
        stamped = self.port.enable_kernel_stamps() if opts.reply_log or em.bus_timing else False
        if opts.reply_log:
            self.timing = ReplyTiming()
        if (opts.reply_log or em.bus_timing) and not stamped and opts.interface != "virtual":
            log.warning("no kernel receive time stamps on this bus: arrivals are read times")
        self.arm = EmulatedArm(
            self.port,
            self.world,
            drop_probability=opts.drop_probability,
            variant=ArmVariant(dof=em.dof, joint_encoders=em.joint_encoders),
            vl2_m_s=em.safety_vl2_m_s,
            pacing=LIVE_PACING if em.bus_timing else NO_PACING,
        )
        self.arm.kernel_arrivals = stamped
        self.cycles: collections.deque[tuple[float, Truth]] = collections.deque(maxlen=CYCLE_RECORDS)
        """(CLOCK_MONOTONIC s, ground truth) at every GET P the pucks answered, newest last (``sim/cycles``:
        the daemon's state carries the same clock's time of the cycle that sent it)."""
        self.arm.on_position_request = self._record_cycle
        self._latest: tuple[float, Truth] = (time.monotonic(), self.world.truth())
        """(CLOCK_MONOTONIC s, ground truth): the answering thread's newest record, for readers."""
        self.truth_ring: TruthRing | None = None
        self._serving = False
        self._stop = threading.Event()
        self.quiet = threading.Event()
        """Set while the cycle is in its quiet part (the answering thread sets and clears it)."""
        self.quiet.set()
        self._thread: threading.Thread | None = None
        self._debt = 0.0

    def _record_cycle(self) -> None:
        t = time.monotonic()
        truth = self.world.truth()
        self.cycles.append((t, truth))
        self._latest = (t, truth)
        ring = self.truth_ring
        if ring is not None:
            ring.write(CYCLE, t, truth)

    def attach_truth_ring(self, ring: TruthRing | None) -> None:
        """Write every truth record to ``ring`` from now on (None: stop); the API's publisher process reads
        it (:mod:`wamrt.api.truth_ring`)."""
        self.truth_ring = ring

    def take_cycles(self) -> list[tuple[float, Truth]]:
        """The cycle records since the last call (oldest first; the oldest are lost past CYCLE_RECORDS).

        Takes no lock (a deque's appends and pops are atomic): a reader never holds up the answering
        thread, even when it is descheduled half-way."""
        out: list[tuple[float, Truth]] = []
        pop = self.cycles.popleft
        while True:
            try:
                out.append(pop())
            except IndexError:
                return out

    def _advance(self, dt: float) -> None:
        """Step physics by the wall-clock time elapsed, in whole physics steps, and tell the world how far
        the present is past the last one (``ArmWorld.lead``; called under the arm lock on every tick).

        While the safety puck is not active the motor pucks are in MODE 0, which brakes the motors: the arm
        is held where it is (time advances, physics does not)."""
        self._debt += dt
        h = self.world.dt
        if self._debt > MAX_DEBT_S:  # a long stall (debugger, suspend): that time is lost, not caught up
            self._debt = h * CATCH_UP_STEPS
        n = min(int(self._debt / h), CATCH_UP_STEPS)
        self._debt -= n * h
        if n:
            self.world.advance(n, braked=self.arm.safety.mode != SafetyMode.ACTIVE)
        self.world.lead = self._debt
        now = time.monotonic()
        if now - self._latest[0] > LATEST_MAX_AGE_S:  # no position requests: the truth of this tick
            self._latest = (now, truth := self.world.truth())
            ring = self.truth_ring
            if ring is not None:
                ring.write(TICK, now, truth)

    def _at_frame(self, elapsed: float) -> None:
        """A frame arrived ``elapsed`` s after the last tick (negative: it arrived during the tick's steps):
        the world answers for that instant, or for the last step's when that is later (called under the arm
        lock). No physics steps here: they wait for the tick, after the reply has gone."""
        self.world.lead = max(0.0, self._debt + elapsed)

    def start(self) -> None:
        """Serve the bus in a thread of its own (:meth:`run`)."""
        self._stop.clear()
        self._thread = threading.Thread(target=self.run, name="emulator", daemon=True)
        self._thread.start()

    def run(self) -> None:
        """Serve the bus in this thread until :attr:`stopping` is set."""
        # What exists now (PyBullet, the model, the bus) lives as long as the emulator: out of the
        # collector's reach, so a full collection while serving walks only new objects. A full collection
        # of everything took 30 ms here, 3.5 s into serving at 1 kHz: 20 position requests unanswered, and
        # the host faults.
        from wamrt.rt.realtime import prepare_loop_thread

        if self.options.priority > 0 or self.options.cpu >= 0:
            for w in prepare_loop_thread(self.options.priority, self.options.cpu):
                log.warning("%s", w)
        gc.collect()
        gc.freeze()
        if self.timing is not None:
            self.timing.watch_collections()
        self._serving = True
        self.arm.run_forever(
            self._stop,
            self._advance,
            self.options.tick_s,
            on_frame=self._at_frame,
            timing=self.timing,
            on_quiet=self._on_quiet,
        )
        self._serving = False

    def _on_quiet(self, quiet: bool) -> None:
        if quiet:
            self.quiet.set()
        else:
            self.quiet.clear()

    def wait_quiet(self, timeout: float, budget_s: float = 200e-6) -> bool:
        """Wait (up to ``timeout`` s) until work of ``budget_s`` s can run in this process without
        delaying an answer: the cycle's quiet part, with the next position request at least ``budget_s``
        away. True when it can (False: timed out; the caller may go ahead, late)."""
        t_end = time.monotonic() + timeout
        while True:
            left = t_end - time.monotonic()
            if left <= 0.0 or not self.quiet.wait(left):
                return False
            if self.arm.schedule.quiet(time.monotonic() + budget_s):
                return True
            time.sleep(50e-6)

    @property
    def stopping(self) -> threading.Event:
        """Set to end :meth:`run` (``stop`` sets it too)."""
        return self._stop

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self.port.close()
        self.world.close()
        if self.bus_log is not None:
            self.bus_log.close()
        if self.timing is not None and self.options.reply_log:
            self.timing.unwatch_collections()
            self.timing.save(self.options.reply_log)

    def press(self, button: str) -> None:
        """Pendant: ``activate``, ``idle``, ``estop`` or ``release``."""
        self.arm.press(button)

    def truth(self) -> Truth:
        """Ground truth now: while serving, the answering thread's latest record (at most
        ``LATEST_MAX_AGE_S`` old, read without a lock); else computed."""
        if self._serving:
            return self._latest[1]
        with self.arm.lock:
            return self.world.truth()

    def status(self) -> dict[str, object]:
        with self.arm.lock:
            return {
                "safety_mode": self.arm.safety.mode.name.lower(),
                "faults": list(self.arm.safety.faults),
                "frames_in": self.arm.frames_in,
                "frames_out": self.arm.frames_out,
                "dropped": self.arm.dropped,
                "before_power_up": self.arm.before_power_up,
                "errors": self.arm.error_counts(),
            }
