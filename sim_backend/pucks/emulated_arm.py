"""The emulated 4-DOF WAM on a CAN bus: motor pucks 1-4 and the safety puck 10 in front of a plant.

Frames received from the bus are dispatched to every puck they address; frames a puck sends go out on the
bus *and* to the other local pucks (on a real bus every node hears every frame: the safety puck hears the
position replies, its heartbeat). Two ways to run it:

- lock-step: call :meth:`EmulatedArm.process_pending` (e.g. as the host driver's ``pump``) and step the
  plant yourself; :class:`LockStepClock` turns the host's sleeps into emulator time;
- real time: :meth:`EmulatedArm.run_forever` in a thread or process.

Fault injection: each received frame is dropped with probability ``drop_probability`` (seeded).

Variants (:class:`ArmVariant`), to test a host against arms it must refuse or handle: a 7-DOF arm (wrist
pucks 5-7 in groups 0, 2, 4; they answer like pucks 1-4 but drive nothing: the plant is the 4-DOF one),
pucks with joint encoders (6-byte position replies), other firmware versions, a safety puck in its boot
firmware.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from sim_backend.encoders import joint_encoder_counts, motor_counts
from sim_backend.pucks.bus_node import ErrorCounter
from sim_backend.pucks.motor_puck import MotorPuck
from sim_backend.pucks.plant_port import PlantPort
from sim_backend.pucks.request_schedule import MAX_DEFER_S, MISS_S, RequestSchedule
from sim_backend.pucks.safety_puck import SafetyPuck
from sim_backend.reply_timing import ReplyTiming
from wamrt.protocol import bus_timing, ids, units
from wamrt.protocol.bus import FramePort
from wamrt.protocol.errors import ProtocolError
from wamrt.protocol.properties import (
    DEFAULT_VL2,
    MOTOR_VERS,
    SAFETY_VERS,
    STAT_READY,
    VELOCITY_SCALE,
    MotorMode,
    MotorProp,
    SafetyMode,
    SafetyProp,
)

log = logging.getLogger(__name__)

_GET_P = bytes((int(MotorProp.P),))
"""The per-cycle position request's payload (GET P)."""

DEFAULT_BOOT_OFFSETS: units.Int4 = (1234, -5678, 910, -1112)
"""Arbitrary power-up encoder offsets (counts): the host must zero the arm to read joint angles."""
WRIST_BOOT_COUNTS = (2345, -3456, 4567)
"""Raw counts of the (immobile) wrist pucks 5-7 of the 7-DOF variant."""
WRIST_IPNM = (6500, 6500, 17474)
"""IPNM of wrist pucks 5-7 (btutil's defaults)."""
DOFS = (4, 7)
SLEEP_MARGIN_S = 120e-6
"""A paced reply's wait sleeps until this long before the reply is due, then polls the clock (a sleeping
thread wakes tens of microseconds late)."""
MAX_STAMP_AGE_S = 0.1
"""A kernel arrival stamp older than this at the read (or later than the read) is not trusted as the frame's
arrival (the wall clock was stepped): the read's time stands in."""


@dataclass(frozen=True, slots=True)
class BusPacing:
    """The emulated CAN bus's own timing (:mod:`wamrt.protocol.bus_timing`), as the pucks apply it. Seconds
    from a frame's arrival at the emulator."""

    latch_s: float = 0.0
    """A position request -> the encoders latched (the positions the replies carry)."""
    replies_s: float = 0.0
    """A position request -> the replies sent (real time only: a lock-step run does not wait)."""
    torque_s: float = 0.0
    """A torque frame -> the torque applied."""


NO_PACING = BusPacing()
"""Answers at once, torques at once (the udp or virtual bus's own timing)."""
LIVE_PACING = BusPacing(bus_timing.LATCH_S, bus_timing.REPLIES_S, bus_timing.TORQUE_S)
"""A 1 Mbit/s bus, the host on the other side of real time."""
LOCKSTEP_PACING = BusPacing(bus_timing.LATCH_S, 0.0, bus_timing.CYCLE_S)
"""A 1 Mbit/s bus in a lock-step run: the cycle's exchange takes no emulator time, so the torque acts the
whole cycle's bus time after the request."""


def _wait_until(t: float) -> None:
    """Return at CLOCK_MONOTONIC ``t`` (s): sleep, then poll the clock for the last ``SLEEP_MARGIN_S``."""
    d = t - time.monotonic() - SLEEP_MARGIN_S
    if d > 0.0:
        time.sleep(d)
    while time.monotonic() < t:
        pass


@dataclass(frozen=True, slots=True)
class ArmVariant:
    """What kind of WAM the emulated pucks are."""

    dof: int = 4
    """4, or 7: wrist pucks 5-7 answer too (the host must refuse a 7-DOF arm)."""
    joint_encoders: bool = False
    """Motor pucks 1-4 have joint encoders: ROLE option 0x4000, 6-byte position replies."""
    motor_vers: int = MOTOR_VERS
    """VERS the motor pucks' main firmware reports."""
    safety_vers: int = SAFETY_VERS
    """VERS the safety puck reports."""
    safety_boot_firmware: bool = False
    """The safety puck is in its boot firmware (STAT 0)."""

    def __post_init__(self) -> None:
        if self.dof not in DOFS:
            raise ValueError(f"dof must be 4 or 7, not {self.dof!r}")
        for name in ("motor_vers", "safety_vers"):
            v = getattr(self, name)
            if not 0 <= v <= 0x7FFF:
                raise ValueError(f"{name} must be within 0..32767, not {v!r}")


class EmulatedArm:
    """Five emulated pucks on one bus, in front of a :class:`PlantPort`."""

    def __init__(
        self,
        port: FramePort,
        plant: PlantPort,
        *,
        drop_probability: float = 0.0,
        seed: int = 0,
        boot_offsets: units.Int4 = DEFAULT_BOOT_OFFSETS,
        variant: ArmVariant | None = None,
        vl2_m_s: float = DEFAULT_VL2 / VELOCITY_SCALE,
        pacing: BusPacing = NO_PACING,
    ) -> None:
        self.port = port
        self.pacing = pacing
        """The emulated bus's timing: when the encoders latch, the replies leave, a torque acts."""
        self._arrived: float | None = None
        """CLOCK_MONOTONIC s at which the frame being handled arrived (real time), None in lock-step."""
        self.kernel_arrivals = False
        """Real time: a received frame's time stamp is the kernel's arrival time (``FramePort``'s
        ``enable_kernel_stamps``). The bus's timing (the latch, the replies) then counts from the frame's
        arrival on the emulator's socket, as a puck's counts from the frame on the wire, not from when the
        answering thread read it: a thread that wakes late still answers on the bus's time."""
        self._wall_minus_mono = time.time() - time.monotonic()
        self.plant = plant
        self.on_position_request: Callable[[], None] | None = None
        """Called (under ``lock``) after the pucks answered a GET P to the arm's group: the instant the
        positions were read (the emulator records ground truth there, ``sim/cycles``)."""
        self.drop_probability = drop_probability
        self._rng = random.Random(seed)
        self.dropped = 0
        self.before_power_up = 0
        """Frames queued on the bus before :meth:`run_forever` began: discarded unanswered."""
        self.frames_in = 0
        self.frames_out = 0
        self.errors = ErrorCounter("emulated arm")
        self.lock = threading.RLock()
        self.variant = v = variant or ArmVariant()
        je = v.joint_encoders
        self.motors = tuple(
            MotorPuck(
                n,
                self._emitter(n),
                self._raw_counter(n - 1),
                boot_offsets[n - 1],
                vers=v.motor_vers,
                joint_counts=self._joint_counter(n - 1) if je else None,
            )
            for n in ids.MOTOR_NODES
        )
        """Pucks 1-4: the plant's motors."""
        self.wrist = tuple(
            MotorPuck(
                n,
                self._emitter(n),
                _constant(WRIST_BOOT_COUNTS[n - 5]),
                vers=v.motor_vers,
                ipnm=WRIST_IPNM[n - 5],
            )
            for n in range(5, v.dof + 1)
        )
        """Pucks 5-7 of the 7-DOF variant (empty on a 4-DOF arm): they answer, the plant has no wrist."""
        motor_nodes = tuple(range(1, v.dof + 1))
        self.safety = SafetyPuck(
            self._emitter(ids.SAFETY),
            self._on_safety_mode,
            vers=v.safety_vers,
            boot_firmware=v.safety_boot_firmware,
            motor_nodes=motor_nodes,
        )
        # The safety board's stored VL2 (m/s, Q4.12): what a host's start-up loads from EEPROM.
        self.safety.eeprom[int(SafetyProp.VL2)] = round(vl2_m_s * VELOCITY_SCALE)
        self.pucks = (*self.motors, *self.wrist, self.safety)
        self._applied: units.Int4 = (0, 0, 0, 0)
        self._tau_joint: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
        self._torques_at = self._request_at = -1.0
        """When the host's last torque frame and last position request arrived (CLOCK_MONOTONIC s; -1: none),
        for what a safety fault reports."""
        self._batching = False
        """Within a frame's dispatch: sent frames reach the local pucks after the dispatch (``_heard``),
        and the encoders are read once (``_counts``)."""
        self._heard: list[tuple[int, int, bytes]] = []
        self._counts: units.Int4 | None = None
        self._reply_ids = tuple(ids.position_reply_id(m.node) for m in self.motors)
        self.schedule = RequestSchedule()
        """The host's request period and phase (real time: :meth:`run_forever`)."""

        self.plant.set_joint_torques((0.0, 0.0, 0.0, 0.0))

    # --- wiring ----------------------------------------------------------------------------------------

    def _raw_counts(self) -> units.Int4:
        counts = self._counts
        if counts is None:
            counts = motor_counts(self.plant.joint_positions(self.pacing.latch_s))
            if self._batching:
                self._counts = counts
        return counts

    def _raw_counter(self, i: int) -> Callable[[], int]:
        def counts() -> int:
            return self._raw_counts()[i]

        return counts

    def _joint_counter(self, i: int) -> Callable[[], int]:
        def counts() -> int:
            return joint_encoder_counts(self.plant.link_positions())[i]

        return counts

    def _emitter(self, node: int) -> Callable[[int, bytes], None]:
        def emit(arb_id: int, data: bytes) -> None:
            self.frames_out += 1
            self.port.send(arb_id, data)
            if self._batching:
                self._heard.append((node, arb_id, data))
            else:
                self._hear(node, arb_id, data)

        return emit

    def _hear(self, node: int, arb_id: int, data: bytes) -> None:
        """The other local pucks hear a frame that puck ``node`` sent."""
        parsed = ids.parse_id(arb_id)
        now = self.plant.time()
        for puck in self.pucks:
            if puck.node != node and puck.accepts(parsed):
                puck.handle_safely(parsed, data, now)

    def _on_safety_mode(self, old: SafetyMode, new: SafetyMode) -> None:
        for m in (*self.motors, *self.wrist):
            if new == SafetyMode.ESTOP:
                m.set_powered(False)
            else:
                m.set_powered(True)
                m.force_mode(MotorMode.TORQUE if new == SafetyMode.ACTIVE else MotorMode.IDLE)
        self._apply_torques()

    def _apply_torques(self, delay: float = 0.0) -> None:
        """The motor pucks' torques to the plant, ``delay`` s from now (a torque frame's time on the bus)."""
        applied = (self.motors[0].torque, self.motors[1].torque, self.motors[2].torque, self.motors[3].torque)
        if applied == self._applied:
            return
        self._applied = applied
        tau_m = (
            applied[0] / self.motors[0].props[int(MotorProp.IPNM)],
            applied[1] / self.motors[1].props[int(MotorProp.IPNM)],
            applied[2] / self.motors[2].props[int(MotorProp.IPNM)],
            applied[3] / self.motors[3].props[int(MotorProp.IPNM)],
        )
        self._tau_joint = units.motor_torque_to_joint(tau_m)
        self.plant.set_joint_torques(self._tau_joint, delay)

    # --- frames ----------------------------------------------------------------------------------------

    def handle_frame(self, arb_id: int, data: bytes) -> None:
        """Dispatch one frame received from the bus to the pucks it addresses."""
        with self.lock:
            self.frames_in += 1
            if self.drop_probability > 0.0 and self._rng.random() < self.drop_probability:
                self.dropped += 1
                return
            if arb_id == ids.ID_GET_P_GROUP4 and data == _GET_P and self._answers_plainly():
                self._answer_positions()
                hook = self.on_position_request
                if hook is not None:
                    hook()
                return
            try:
                parsed = ids.parse_id(arb_id)
            except ProtocolError as exc:
                self.errors.count(exc.kind, str(exc))
                return
            if parsed.from_node != ids.HOST:
                if parsed.from_node in ids.ARM_NODES:
                    self.errors.count("foreign_arm_frame", f"{arb_id:#x}")
                return  # another node's traffic: not addressed to us
            now = self.plant.time()
            # Every addressed puck answers before any hears another's answer: on a real bus the four
            # position replies follow the request within microseconds, whatever the safety puck makes of
            # them. One encoder reading serves the four (the same instant: no physics in between).
            self._batching = True
            try:
                for puck in self.pucks:
                    if puck.accepts(parsed):
                        puck.handle_safely(parsed, data, now)
            finally:
                self._batching = False
                self._counts = None
            heard = self._heard
            while heard:
                self._hear(*heard.pop(0))
            self._apply_torques(self.pacing.torque_s)
            hook = self.on_position_request
            if hook is not None and parsed.group and parsed.to == ids.GROUP_WAM and data == _GET_P:
                hook()

    def _answers_plainly(self) -> bool:
        """Every motor puck would answer a GET P with its 3-byte position and nothing else: powered, in its
        main firmware, not waking (a 4-DOF arm with motor encoders only)."""
        if self.wrist or self.variant.joint_encoders:
            return False
        return all(m.powered and m.wake_at is None and m.stat == STAT_READY for m in self.motors)

    def _answer_positions(self) -> None:
        """The four position replies of a GET P to group 4 (what :meth:`MotorPuck.handle` sends, from one
        encoder reading, latched ``pacing.latch_s`` after the request), back to back when the last would have
        left the bus (``pacing.replies_s`` after the request arrived, real time); then the other pucks hear
        them."""
        counts = motor_counts(self.plant.joint_positions(self.pacing.latch_s))
        port = self.port
        sent = []
        arrived = self._arrived
        if arrived is not None and self.pacing.replies_s > 0.0:
            _wait_until(arrived + self.pacing.replies_s)
        for i, m in enumerate(self.motors):
            payload = m.position_reply(counts[i])
            if payload is not None:
                self.frames_out += 1
                port.send(self._reply_ids[i], payload)
                sent.append((m.node, self._reply_ids[i], payload))
        for node, arb_id, payload in sent:
            self._hear(node, arb_id, payload)

    def tick(self) -> None:
        """Time-driven behaviour: wake timers, safety velocity/heartbeat checks, torque output."""
        with self.lock:
            now = self.plant.time()
            for m in self.motors:
                m.tick(now)
            for m in self.wrist:
                m.tick(now)
            elbow, tool = self.plant.elbow_and_tool_speed()
            known, tau = len(self.safety.faults), self._tau_joint  # a fault idles the motors: torques 0
            self.safety.tick(now, elbow, tool)
            if len(self.safety.faults) > known:
                self._report_faults(known, elbow, tool, tau)
            self._apply_torques()

    def _report_faults(
        self, known: int, elbow: float, tool: float, tau: tuple[float, float, float, float]
    ) -> None:
        """Log the safety faults after the first ``known`` with what the arm was doing: the elbow's and the
        tool's speed (m/s) against VL2, the joint torques applied until then ``tau`` (N m, J2 and J4), and
        how long ago the host's last torque frame and position request arrived (ms: what tells a silent host
        from a fast arm)."""
        mono = time.monotonic()
        vl2 = self.safety.props[int(SafetyProp.VL2)] / VELOCITY_SCALE

        def ago(t: float) -> str:
            return f"{1e3 * (mono - t):.1f} ms ago" if t >= 0.0 else "never"

        for name in self.safety.faults[known:]:
            log.info(
                "safety puck fault: %s: elbow %.3f m/s, tool %.3f m/s (VL2 %.2f m/s); torques J2 %+.2f, "
                "J4 %+.2f N m; the host's last torques %s, last position request %s",
                name,
                elbow,
                tool,
                vl2,
                tau[1],
                tau[3],
                ago(self._torques_at),
                ago(self._request_at),
            )

    def process_pending(self, max_frames: int = 10_000) -> int:
        """Handle every frame already received (no waiting), then :meth:`tick`. Returns frames handled."""
        n = 0
        while n < max_frames:
            frame = self.port.recv(0.0)
            if frame is None:
                break
            self.handle_frame(frame[0], frame[1])
            n += 1
        self.tick()
        return n

    def press(self, button: str) -> None:
        """Pendant button: ``activate``, ``idle``, ``estop`` or ``release``."""
        with self.lock:
            self.safety.press(button, self.plant.time())
            self._apply_torques()

    def error_counts(self) -> dict[str, int]:
        """Protocol errors per kind, summed over the arm and its pucks."""
        out = dict(self.errors.counts)
        for p in self.pucks:
            for k, v in p.errors.counts.items():
                out[k] = out.get(k, 0) + v
        return out

    # --- real time -------------------------------------------------------------------------------------

    def run_forever(
        self,
        stop_event: threading.Event,
        on_step: Callable[[float], None] | None = None,
        period_s: float = 0.001,
        on_frame: Callable[[float], None] | None = None,
        timing: ReplyTiming | None = None,
        on_quiet: Callable[[bool], None] | None = None,
    ) -> None:
        """Serve the bus until ``stop_event`` is set: frames are answered as they arrive; every ``period_s``
        ``on_step(dt)`` (e.g. advance the plant by the wall-clock time elapsed) and :meth:`tick` run.

        ``on_frame(elapsed)`` runs before each frame is handled, with the time since the last ``on_step``
        (s): the plant can then answer for the frame's arrival instant (``ArmWorld.lead``) without stepping
        its physics between a request and its reply. The steps keep clear of the host's next position
        request (:class:`RequestSchedule`: none starts just before one is due, the thread polls for it);
        ``on_quiet(True)`` runs when work off the answering path may start (after a step in the cycle's
        quiet part), ``on_quiet(False)`` when it must not (a request is near). ``timing``: where each GET
        P's arrival, read and answer, and each step's interval, are recorded."""
        # Frames that queued on our socket before we served (a host polling while this process started)
        # were sent to pucks that were not powered yet: a real puck never sees them. Answering them all now
        # would burst hundreds of stale replies onto the bus.
        port = self.port
        while port.recv(0.0) is not None:
            self.before_power_up += 1
        sched = self.schedule
        quiet_signalled = False
        last = time.monotonic()
        next_tick = last + period_s
        while not stop_event.is_set():
            now = time.monotonic()
            # Wait for a frame until the step may run (its time, in the cycle's quiet part) or, when a
            # request is near, poll for it.
            t_step = (
                next_tick
                if sched.quiet(next_tick)
                else min(sched.quiet_from(next_tick), next_tick + MAX_DEFER_S)
            )
            if sched.spinning(now):
                if quiet_signalled and on_quiet is not None:
                    on_quiet(False)
                    quiet_signalled = False
                port.spin_s = 1.0
                timeout = min(t_step, sched.next_at + MISS_S) - now
            else:
                port.spin_s = 0.0
                # Sleep until the step or the start of polling; a request already missed is not waited
                # for by polling (the thread would spin at its priority until the host's next frame, and
                # take the CPU a late host needs).
                spin_from = sched.spin_from()
                timeout = (min(t_step, spin_from) if spin_from > now else t_step) - now
            frame = port.recv(max(0.0, timeout))
            now = time.monotonic()
            if frame is not None:
                arrival = self.arrival(frame[2], now)
                if on_frame is not None:
                    with self.lock:
                        on_frame(arrival - last)
                self._serve(frame, now, timing, arrival)
            if now >= next_tick and (sched.quiet(now) or now >= next_tick + MAX_DEFER_S):
                t_step = time.monotonic()
                if on_step is not None:
                    with self.lock:
                        on_step(now - last)
                if timing is not None:
                    timing.interval("physics", t_step, time.monotonic())
                self._wall_minus_mono = time.time() - time.monotonic()
                last = now
                next_tick = max(next_tick + period_s, now)
                # Frames that queued up while this process was not scheduled arrived in time: handle them
                # before the safety puck's timers run, or a stall of the emulator itself would look like a
                # lost heartbeat from the host.
                while (pending := port.recv(0.0)) is not None:
                    t_read = time.monotonic()
                    self._serve(pending, t_read, timing, self.arrival(pending[2], t_read))
                self.tick()
                if on_quiet is not None and sched.quiet(time.monotonic()):
                    on_quiet(True)
                    quiet_signalled = True
        port.spin_s = 0.0

    def arrival(self, stamp: float, t_read: float) -> float:
        """When a frame read at ``t_read`` (CLOCK_MONOTONIC s) arrived: its kernel stamp ``stamp``
        (CLOCK_REALTIME s) on the monotonic clock when :attr:`kernel_arrivals` and the stamp is plausible,
        else ``t_read``."""
        if not self.kernel_arrivals:
            return t_read
        t = stamp - self._wall_minus_mono
        return t if t_read - MAX_STAMP_AGE_S <= t <= t_read else t_read

    def _serve(
        self,
        frame: tuple[int, bytes, float],
        t_read: float,
        timing: ReplyTiming | None,
        arrival: float | None = None,
    ) -> None:
        """Handle one received frame (real time) that arrived at ``arrival`` (default: ``t_read``;
        CLOCK_MONOTONIC s), noting the host's cycle for the schedule."""
        arb_id, data = frame[0], frame[1]
        arrived = t_read if arrival is None else arrival
        self._arrived = arrived
        try:
            self.handle_frame(arb_id, data)
        finally:
            self._arrived = None
        if arb_id == ids.ID_GET_P_GROUP4 and data == _GET_P:
            self._request_at = arrived
            self.schedule.request(arrived)
            if timing is not None:
                # The emulator's own latency: the paced wait for the bus is not the emulator being slow.
                timing.request(arrived, t_read, self.port.sent_at - self.pacing.replies_s)
        elif arb_id == ids.ID_TORQUES:
            self._torques_at = arrived
            self.schedule.torques()


def _constant(value: int) -> Callable[[], int]:
    def counts() -> int:
        return value

    return counts


class LockStepClock:
    """A host-side ``sleep`` that advances emulator time instead of waiting (lock-step runs).

    ``advance(dt)`` steps the plant by ``dt`` s; the arm handles its frames every ``max_step_s``.
    """

    def __init__(self, arm: EmulatedArm, advance: Callable[[float], None], max_step_s: float = 0.001) -> None:
        self.arm = arm
        self.advance = advance
        self.max_step_s = max_step_s

    def sleep(self, dt: float) -> None:
        """Advance emulator time by ``dt`` s in steps, handling frames in between."""
        self.arm.process_pending()
        while dt > 1e-12:
            h = min(dt, self.max_step_s)
            self.advance(h)
            self.arm.process_pending()
            dt -= h
