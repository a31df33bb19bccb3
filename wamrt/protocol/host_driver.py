"""Host side of the WAM puck protocol: libbarrett's start-up sequence and the 6-frame control cycle.

Start-up (:meth:`HostDriver.startup`, `shared/design/wam-can-protocol.md` "Start-up"):
enumerate (GET STAT to 1..31, 1 ms apart) -> wait for safety MODE idle -> wake pucks in STAT 0 (SET STAT = 2,
10 ms apart, wait, check STAT = 2, re-read VERS) -> GET CTS, IPNM per puck -> SET MODE = 0 to group 4 ->
if safety ZERO != 1: SET IFAULT = 5, SET P from the home pose, SET ZERO = 1 -> one position read.
Then run :meth:`HostDriver.cycle` at the loop rate (500 Hz) and wait for the operator to activate
(:meth:`HostDriver.wait_until_active` polls safety MODE while cycling).

Per cycle: ``0x404 [30]`` -> four replies 0x423/0x443/0x463/0x483 collected until a deadline -> one
packed-torque frame on 0x401. Safety MODE and PEN are read every ``safety_poll_cycles`` cycles (2 extra
frames each) and as soon as the pucks go quiet. The driver reports (typed :class:`JointReading`, events);
what to do about it (hold last command, fault the loop) is the caller's policy.

Works in lock-step (pass ``pump`` = the emulator's ``process_pending`` and a ``sleep`` that advances
emulator time) and across processes (defaults: wall-clock sleep, no pump).
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import Enum
from typing import Any

from wamrt.protocol import codec, ids, units
from wamrt.protocol.bus import FramePort
from wamrt.protocol.codec import FieldState, PenState
from wamrt.protocol.errors import ProtocolError, StartupError
from wamrt.protocol.properties import (
    MOTOR_TABLE,
    MOTOR_VERS,
    ROLE_SAFETY,
    ROLE_TATER,
    SAFETY_TABLE,
    SAFETY_VERS,
    STAT_READY,
    STAT_RESET,
    MotorMode,
    MotorProp,
    SafetyMode,
    SafetyProp,
)
from wamrt.values import Value

log = logging.getLogger(__name__)

Vec4 = units.Vec4
HOME: Vec4 = (0.0, -2.0, 0.0, 3.13)
"""libbarrett's wam4 home pose (rad), used to zero the pucks."""
ZERO_TORQUE: Vec4 = (0.0, 0.0, 0.0, 0.0)


class LinkState(Enum):
    """Position replies of one cycle."""

    OK = "ok"
    """All four pucks replied."""
    PARTIAL = "partial"
    """Some replies missing (counted); the missing pucks' last counts are reused (stale): ``q`` is then
    not a consistent measurement (a stale motor of the J2/J3 differential pair corrupts J2) and a
    controller should treat the cycle as missing."""
    SILENT = "silent"
    """No reply at all (E-stop, unplugged bus, dead emulator)."""


class EventKind(Enum):
    """What the driver tells its caller, once, when it happens."""

    SAFETY_MODE = "safety_mode"
    """Safety MODE changed; ``value`` is the new :class:`SafetyMode`."""
    SAFETY_FAULT = "safety_fault"
    """A PEN field went to fault; ``value`` is its name (velocity, torque, voltage, heartbeat, other)."""
    ESTOP = "estop"
    """The pucks are silent and the safety puck reports E-stop."""
    REPLIES_LOST = "replies_lost"
    """``silent_limit`` cycles in a row without any position reply: the caller should fault."""
    REPLIES_RESTORED = "replies_restored"
    """Position replies are back after a silent period."""


@dataclass(frozen=True, slots=True)
class DriverEvent:
    """One event, stamped with the cycle number at which the driver noticed it."""

    kind: EventKind
    cycle: int
    value: Any = None
    """REPLIES_LOST / RESTORED: the silent cycles (int); SAFETY_MODE: the mode; SAFETY_FAULT: the field."""


class JointReading(Value):
    """Result of one cycle (read-only by convention: the driver builds a new one each cycle).

    ``q``: WAM joint angles J1..J4 (rad) from the counts via p2jp (stale counts of missing pucks reused);
    ``counts``: motor encoder counts; ``fresh``: bit i set if puck i+1 answered this cycle's GET P;
    ``rtt_s``: GET P sent -> last reply received (s), NaN if incomplete; ``wait_s``: time this cycle spent
    blocked waiting for frames (s), so ``cycle time - wait_s`` is the driver's own work.

    Late replies (answers to an earlier GET P: the reply-to-request pairing has no sequence number) are
    never taken as fresh: replies received before this cycle's GET P are stale by construction; in the
    collection window a reply from a puck that still owed the previous cycle's answer is *tentative* until
    order decides it: a second reply from the same puck, or any reply from a puck that owed nothing (both
    certainly answer this GET P), makes every tentative reply received before it stale (the pucks answer a
    GET P in a burst and the bus keeps order); a tentative reply nothing contradicted by the deadline is
    taken as this cycle's (the previous request was lost, not late).

    A value class (``wamrt.values``): a frozen dataclass's generated ``__init__`` was about a fifth of the
    driver's read in a perf profile of the live loop.
    """

    FIELDS = (
        "cycle",
        "t",
        "q",
        "counts",
        "fresh",
        "replies",
        "link",
        "silent_cycles",
        "safety_mode",
        "pen",
        "estop",
        "rtt_s",
        "events",
        "wait_s",
    )

    cycle: int
    t: float
    q: Vec4
    counts: units.Int4
    fresh: int
    replies: int
    link: LinkState
    silent_cycles: int
    safety_mode: SafetyMode | None
    pen: PenState | None
    estop: bool
    rtt_s: float
    events: tuple[DriverEvent, ...]
    wait_s: float

    def __init__(
        self,
        cycle: int,
        t: float,
        q: Vec4,
        counts: units.Int4,
        fresh: int,
        replies: int,
        link: LinkState,
        silent_cycles: int,
        safety_mode: SafetyMode | None,
        pen: PenState | None,
        estop: bool,
        rtt_s: float,
        events: tuple[DriverEvent, ...],
        wait_s: float = 0.0,
    ) -> None:
        self.cycle = cycle
        self.t = t
        self.q = q
        self.counts = counts
        self.fresh = fresh
        self.replies = replies
        self.link = link
        self.silent_cycles = silent_cycles
        self.safety_mode = safety_mode
        self.pen = pen
        self.estop = estop
        self.rtt_s = rtt_s
        self.events = events
        self.wait_s = wait_s

    @property
    def q_planar(self) -> tuple[float, float]:
        """Planar joint angles (WAM J2, J4), rad."""
        return (self.q[1], self.q[3])


@dataclass
class HostConfig:
    """Timing and policy knobs (seconds unless stated)."""

    reply_timeout_s: float = 0.0015
    """Deadline for the four position replies, from the GET P."""
    property_timeout_s: float = 0.1
    property_retries: int = 3
    enumerate_wait_s: float = 0.001
    enumerate_settle_s: float = 0.02
    wake_spacing_s: float = 0.010
    wake_wait_s: float = 1.0
    safety_idle_timeout_s: float = 10.0
    safety_idle_poll_s: float = 0.05
    safety_poll_cycles: int = 20
    """Read safety MODE (and PEN the cycle after) every this many cycles; 0 = never (only when quiet)."""
    silent_query_cycles: int = 3
    """Consecutive silent cycles before the safety puck is asked (then every 5 silent cycles)."""
    silent_limit: int = 20
    """Consecutive silent cycles that raise :attr:`EventKind.REPLIES_LOST`."""
    home: Vec4 = HOME
    ifault: int = 5
    warm_up: bool = True
    """:meth:`HostDriver.warm_up` warms the port's send path (``FramePort.warm_up``); False: a no-op."""


@dataclass
class StartupInfo:
    """What start-up found and did."""

    nodes: tuple[int, ...]
    woken: tuple[int, ...]
    cts: tuple[int, int, int, int]
    ipnm: tuple[float, float, float, float]
    zeroed: bool
    safety_mode: SafetyMode
    duration_s: float
    counters: dict[str, int] = field(default_factory=dict)


_POSITION_REPLY_INDEX: dict[int, int] = {rid: i for i, rid in enumerate(ids.POSITION_REPLY_IDS)}
"""Position reply id of motor puck i+1 -> i."""


def _no_pump() -> None:
    pass


class HostDriver:
    """The host (node 0) of one 4-DOF WAM on a :class:`FramePort`."""

    def __init__(
        self,
        port: FramePort,
        config: HostConfig | None = None,
        *,
        pump: Callable[[], object] | None = None,
        sleep: Callable[[float], None] = time.sleep,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.port = port
        self.cfg = config or HostConfig()
        self.pump: Callable[[], object] = pump or _no_pump
        self.sleep = sleep
        self.clock = clock
        self.cts: tuple[int, int, int, int] = (units.DEFAULT_CTS,) * 4
        self.ipnm: Vec4 = (units.DEFAULT_IPNM,) * 4
        self.errors: dict[str, int] = {}
        """Malformed or unexpected frames, per kind."""
        # Counters (see ``stats``): plain ints, not a dict, since several change every cycle.
        self.n_cycles = 0
        self.n_missing_replies = 0
        self.n_late_replies = 0
        self.n_tentative_replies = 0
        self.n_duplicate_replies = 0
        self.n_silent_cycles = 0
        self.n_safety_polls = 0
        self.n_frames_sent = 0
        self.n_frames_received = 0
        self.safety_mode: SafetyMode | None = None
        self.pen: PenState | None = None
        self.estop = False
        self._replies: dict[tuple[int, int], int] = {}
        self._counts = [0, 0, 0, 0]
        self._fresh = 0
        self._owed = 0
        """Bit i: puck i+1 has not yet answered the previous GET P (its reply may still come, late)."""
        self._tentative = 0
        """Bit i: puck i+1's reply in this window may be the late answer to the previous GET P."""
        self._collecting = False
        self._cycle = 0
        self._silent = 0
        self._events: list[DriverEvent] = []
        self._last_rx = 0.0
        self._get_p_msg = codec.GET_P_PAYLOAD
        self._get_mode = codec.encode_get(int(SafetyProp.MODE))
        self._get_pen = codec.encode_get(int(SafetyProp.PEN))
        self._queued: list[bytes] = []
        """Safety-puck requests :meth:`read` scheduled, sent by :meth:`spin_poll` (or the next read)."""

    @property
    def stats(self) -> dict[str, int]:
        """Reply and frame counters since construction (a new dict on every call)."""
        return {
            "cycles": self.n_cycles,
            "missing_replies": self.n_missing_replies,
            "late_replies": self.n_late_replies,
            "tentative_replies": self.n_tentative_replies,
            "duplicate_replies": self.n_duplicate_replies,
            "silent_cycles": self.n_silent_cycles,
            "safety_polls": self.n_safety_polls,
            "frames_sent": self.n_frames_sent,
            "frames_received": self.n_frames_received,
        }

    # --- frames ----------------------------------------------------------------------------------------

    def _send(self, arb_id: int, data: bytes) -> None:
        self.n_frames_sent += 1
        self.port.send(arb_id, data)
        self.pump()

    def _error(self, kind: str, detail: str) -> None:
        n = self.errors.get(kind, 0)
        self.errors[kind] = n + 1
        if n == 0:
            log.warning("host: first %s frame (%s); further ones are only counted", kind, detail)

    def _poll_rx(self, timeout: float) -> bool:
        """Receive and dispatch at most one frame; False on timeout."""
        frame = self.port.recv(timeout)
        if frame is None:
            return False
        self.n_frames_received += 1
        self._dispatch(frame[0], frame[1])
        return True

    def _drain(self) -> None:
        while self._poll_rx(0.0):
            pass

    def _dispatch(self, arb_id: int, data: bytes) -> None:
        i = _POSITION_REPLY_INDEX.get(arb_id)
        if i is not None:  # four per cycle: straight to the position bookkeeping
            try:
                self._on_position(i, codec.decode_position(data))
            except ProtocolError as exc:
                self._error(exc.kind, f"{arb_id:#x} {data.hex()}: {exc}")
            return
        try:
            parsed = ids.parse_id(arb_id)
        except ProtocolError as exc:
            self._error(exc.kind, str(exc))
            return
        frm = parsed.from_node
        if frm == ids.HOST:
            self._error("from_host", f"{arb_id:#x}")
            return
        if frm not in ids.ARM_NODES:
            self._error("unknown_node", f"{arb_id:#x}")
            return
        try:
            # (Position replies of the motor pucks were dispatched above, by id.)
            if parsed.group and parsed.to == ids.GROUP_PROPERTY:
                prop, value = codec.decode_reply(data)
                table = SAFETY_TABLE if frm == ids.SAFETY else MOTOR_TABLE
                if not table.known(prop):
                    self._error("unknown_property", f"{arb_id:#x} prop {prop}")
                    return
                self._replies[(frm, prop)] = value
                if frm == ids.SAFETY:
                    self._on_safety(prop, value)
            else:
                self._error("unexpected_id", f"{arb_id:#x}")
        except ProtocolError as exc:
            self._error(exc.kind, f"{arb_id:#x} {data.hex()}: {exc}")

    def _on_position(self, i: int, counts: int) -> None:
        bit = 1 << i
        if not self._collecting:
            # Before this cycle's GET P (or after the window): an answer to an earlier request.
            if self._owed & bit:
                self._owed &= ~bit
                self.n_late_replies += 1
            else:
                self.n_duplicate_replies += 1
            self._counts[i] = counts
            return
        if self._fresh & bit:
            self.n_duplicate_replies += 1
            self._counts[i] = counts
            return
        if self._owed & bit and not self._tentative & bit:
            # Maybe the late answer to the previous GET P, maybe this one's (the previous was lost).
            self._owed &= ~bit
            self._tentative |= bit
            self._counts[i] = counts
            return
        # Certainly an answer to this GET P: tentative replies received before it were late.
        if self._tentative:
            self.n_late_replies += (
                (self._tentative & 1)
                + (self._tentative >> 1 & 1)
                + (self._tentative >> 2 & 1)
                + (self._tentative >> 3 & 1)
            )
            self._tentative = 0
        self._owed = 0
        self._counts[i] = counts
        self._fresh |= bit

    def _on_safety(self, prop: int, value: int) -> None:
        if prop == SafetyProp.MODE:
            try:
                mode = SafetyMode(value)
            except ValueError:
                self._error("bad_value", f"safety MODE {value}")
                return
            if mode != self.safety_mode:
                self.safety_mode = mode
                self._events.append(DriverEvent(EventKind.SAFETY_MODE, self._cycle, mode))
            estop = mode == SafetyMode.ESTOP
            if estop and not self.estop:
                self._events.append(DriverEvent(EventKind.ESTOP, self._cycle, None))
            self.estop = estop
        elif prop == SafetyProp.PEN:
            try:
                pen = codec.decode_pen(value)
            except ProtocolError as exc:
                self._error(exc.kind, str(exc))
                return
            old = self.pen
            for name, state in zip(PenState._fields, pen, strict=True):
                if state == FieldState.FAULT and (old is None or getattr(old, name) != FieldState.FAULT):
                    self._events.append(DriverEvent(EventKind.SAFETY_FAULT, self._cycle, name))
            self.pen = pen

    # --- properties ------------------------------------------------------------------------------------

    def try_get(self, node: int, prop: int, timeout: float) -> int | None:
        """GET ``prop`` of ``node`` once; the value, or None if no reply within ``timeout`` s."""
        key = (node, prop)
        self._replies.pop(key, None)
        self._send(node, codec.encode_get(prop))
        deadline = self.clock() + timeout
        while key not in self._replies:
            remaining = deadline - self.clock()
            if remaining <= 0.0 or not self._poll_rx(remaining):
                if key in self._replies:
                    break
                if remaining <= 0.0:
                    return None
        return self._replies.pop(key)

    def get_property(self, node: int, prop: int) -> int:
        """GET with retries; raises :class:`StartupError` if the puck never answers."""
        for _ in range(self.cfg.property_retries):
            value = self.try_get(node, prop, self.cfg.property_timeout_s)
            if value is not None:
                return value
        raise StartupError(f"node {node} did not answer GET {prop}")

    def set_property(
        self, to: int, prop: int, value: int, *, group: bool = False, handshake: bool = True
    ) -> None:
        """SET ``prop`` = ``value`` on a node (or group); directed SETs are followed by a GET STAT handshake.

        Always DLC 6, whatever the property's width, as libbarrett sends every SET.
        """
        self._send(ids.make_id(group, ids.HOST, to), codec.encode_set(prop, value))
        if handshake and not group:
            self.get_property(to, int(MotorProp.STAT))

    # --- start-up --------------------------------------------------------------------------------------

    def enumerate(self) -> dict[int, int]:
        """GET STAT to ids 1..31, ``enumerate_wait_s`` apart; {node: STAT} of the responders."""
        for key in [k for k in self._replies if k[1] == MotorProp.STAT]:
            del self._replies[key]
        for node in range(ids.MIN_NODE, ids.MAX_NODE + 1):
            self._send(node, codec.encode_get(int(MotorProp.STAT)))
            self.sleep(self.cfg.enumerate_wait_s)
            self._drain()
        self.sleep(self.cfg.enumerate_settle_s)
        self._drain()
        return {n: v for (n, p), v in self._replies.items() if p == MotorProp.STAT}

    def _read_safety_mode(self) -> SafetyMode:
        value = self.get_property(ids.SAFETY, int(SafetyProp.MODE))
        return SafetyMode(value)

    def startup(self) -> StartupInfo:
        """libbarrett's start-up sequence; raises :class:`StartupError` if the arm is not a usable WAM."""
        t0 = self.clock()
        self._owed = 0  # a new session: no earlier request is awaited any more
        self._tentative = 0
        found = self.enumerate()
        if ids.SAFETY not in found:
            raise StartupError(f"no safety puck on the bus (found {sorted(found)})")
        deadline = t0 + self.cfg.safety_idle_timeout_s
        mode = self._read_safety_mode()
        while mode != SafetyMode.IDLE:
            if self.clock() > deadline:
                raise StartupError(f"safety puck not idle (MODE {mode.name}); press Shift-Idle")
            self.sleep(self.cfg.safety_idle_poll_s)
            mode = self._read_safety_mode()
        if not all(n in found for n in ids.MOTOR_NODES):  # pucks were unpowered (E-stop): look again
            found = self.enumerate()
        missing = [n for n in ids.MOTOR_NODES if n not in found]
        if missing or any(n in found for n in (5, 6, 7)):
            raise StartupError(f"not a 4-DOF WAM: found {sorted(found)}")
        for n in (*ids.MOTOR_NODES, ids.SAFETY):
            role = self.get_property(n, int(MotorProp.ROLE)) & 0x1F
            if role != (ROLE_SAFETY if n == ids.SAFETY else ROLE_TATER):
                raise StartupError(f"node {n} has ROLE {role}")
        if self.get_property(ids.SAFETY, int(SafetyProp.VERS)) < SAFETY_VERS:
            raise StartupError("safety firmware older than VERS 61")
        # Wake
        woken = tuple(n for n in ids.MOTOR_NODES if found[n] == STAT_RESET)
        for n in woken:
            self._send(n, codec.encode_set(int(MotorProp.STAT), STAT_READY))
            self.sleep(self.cfg.wake_spacing_s)
        if woken:
            self.sleep(self.cfg.wake_wait_s)
        for n in ids.MOTOR_NODES:
            if self.get_property(n, int(MotorProp.STAT)) != STAT_READY:
                raise StartupError(f"puck {n} did not wake")
            if self.get_property(n, int(MotorProp.VERS)) < MOTOR_VERS:
                raise StartupError(f"puck {n} firmware older than VERS {MOTOR_VERS}")
        # Units
        self.cts = (
            self.get_property(1, int(MotorProp.CTS)),
            self.get_property(2, int(MotorProp.CTS)),
            self.get_property(3, int(MotorProp.CTS)),
            self.get_property(4, int(MotorProp.CTS)),
        )
        self.ipnm = (
            float(self.get_property(1, int(MotorProp.IPNM))),
            float(self.get_property(2, int(MotorProp.IPNM))),
            float(self.get_property(3, int(MotorProp.IPNM))),
            float(self.get_property(4, int(MotorProp.IPNM))),
        )
        if min(self.cts) <= 0 or min(self.ipnm) <= 0:
            raise StartupError(f"bad CTS {self.cts} or IPNM {self.ipnm}")
        self.set_property(ids.GROUP_WAM, int(MotorProp.MODE), int(MotorMode.IDLE), group=True)
        # Zero
        zeroed = False
        if self.get_property(ids.SAFETY, int(SafetyProp.ZERO)) != 1:
            self.set_property(ids.SAFETY, int(SafetyProp.IFAULT), self.cfg.ifault)
            home_counts = units.joint_to_counts(self.cfg.home, self.cts)
            for n in ids.MOTOR_NODES:
                self.set_property(n, int(MotorProp.P), home_counts[n - 1])
            self.set_property(ids.SAFETY, int(SafetyProp.ZERO), 1)
            zeroed = True
        self.safety_mode = self._read_safety_mode()
        self.estop = self.safety_mode == SafetyMode.ESTOP
        self.pen = codec.decode_pen(self.get_property(ids.SAFETY, int(SafetyProp.PEN)))
        # A puck that reported STAT ready must also answer GET P: one that rebooted into its boot firmware
        # since (power lost and back) answers neither, and the arm would fault at once. Failing here lets
        # the caller retry the whole start-up, which wakes it again.
        fresh = self._read_positions()
        if fresh != 0xF:
            silent = [n for n in ids.MOTOR_NODES if not fresh >> (n - 1) & 1]
            raise StartupError(f"pucks {silent} do not answer GET P after start-up")
        self._silent = 0  # a new session: the silent-cycle count (and its REPLIES_LOST event) starts over
        return StartupInfo(
            nodes=tuple(sorted(found)),
            woken=woken,
            cts=self.cts,
            ipnm=self.ipnm,
            zeroed=zeroed,
            safety_mode=self.safety_mode,
            duration_s=self.clock() - t0,
            counters=dict(self.errors),
        )

    def _read_positions(self) -> int:
        """One GET P with the collection deadline (retried); bitmask of pucks that replied."""
        for _ in range(self.cfg.property_retries):
            self._collect_positions(max(self.cfg.reply_timeout_s, self.cfg.property_timeout_s))
            if self._fresh == 0xF:
                break
        return self._fresh

    def _collect_positions(self, timeout: float) -> float:
        """Send GET P to group 4 and collect replies until all four arrived or ``timeout``; returns RTT."""
        self._drain()
        self._fresh = 0
        self._tentative = 0
        self._collecting = True
        t0 = self.clock()
        self._send(ids.ID_GET_P_GROUP4, self._get_p_msg)
        deadline = t0 + timeout
        rtt = math.nan
        while True:
            if self._fresh | self._tentative == 0xF:
                rtt = self.clock() - t0
                break
            remaining = deadline - self.clock()
            if remaining <= 0.0:
                # Frames already queued count: a late wake-up of this thread must not turn them into losses.
                while self._fresh | self._tentative != 0xF and self._poll_rx(0.0):
                    pass
                if self._fresh | self._tentative == 0xF:
                    rtt = self.clock() - t0
                break
            self._poll_rx(remaining)
        self._collecting = False
        if self._tentative:  # nothing contradicted them: the previous request had been lost
            self.n_tentative_replies += 1
            self._fresh |= self._tentative
            self._tentative = 0
        self._owed = 0xF & ~self._fresh
        return rtt

    # --- cycle -----------------------------------------------------------------------------------------

    def cycle(self, tau: tuple[float, float] | Vec4 = ZERO_TORQUE) -> JointReading:
        """One control cycle with a torque known in advance: :meth:`read` then :meth:`send_torques`.

        A controller that computes its torque from this cycle's positions calls the two halves itself.
        """
        reading = self.read()
        self.send_torques(tau)
        return reading

    def send_torques(self, tau: tuple[float, float] | Vec4) -> None:
        """The packed-torque frame on 0x401 (the sixth frame of a cycle).

        ``tau``: joint torques (N m), either planar (J2, J4) or WAM J1..J4; converted with j2mt * IPNM,
        floored and saturated to +-8191 puck units. NaN torques are sent as 0 (counted as ``nan_torque``).
        """
        if len(tau) == 2:
            t4: Vec4 = (0.0, tau[0], 0.0, tau[1])
        else:
            t4 = tau
        if t4[0] != t4[0] or t4[1] != t4[1] or t4[2] != t4[2] or t4[3] != t4[3]:
            self._error("nan_torque", str(t4))
            t4 = ZERO_TORQUE
        pt = units.joint_torque_to_puck(t4, self.ipnm)
        self._send(ids.ID_TORQUES, codec.encode_torques(pt[0], pt[1], pt[2], pt[3]))

    def _send_queued(self) -> None:
        for payload in self._queued:
            self._send(ids.ID_HOST_TO_SAFETY, payload)
            if payload is self._get_mode:
                self.n_safety_polls += 1
        self._queued.clear()

    # --- between cycles ------------------------------------------------------------------------------

    def spin_poll(self) -> None:
        """Work for the loop's spin before its release (a :class:`wamrt.rt.scheduler.SpinWork`): send the
        safety-puck requests the last :meth:`read` scheduled and, on the udp fast path, receive and dispatch
        what has arrived (their replies, late position replies). So the low-rate safety poll's frames stay
        out of the cycle, whose time is the controller's. Called on every turn of the spin: a few
        microseconds at most (one frame handled), a poll of the socket otherwise."""
        if self._queued:
            self._send_queued()
        port = self.port
        if port.fast:
            self._drain()

    def warm_up(self) -> None:
        """The spin's warm-up call (:class:`wamrt.rt.scheduler.SpinWork`): ``FramePort.warm_up`` unless
        ``HostConfig.warm_up`` is off."""
        if self.cfg.warm_up:
            self.port.warm_up()

    def read(self) -> JointReading:
        """The first five frames of a cycle: GET P to group 4 and the four position replies (deadline),
        plus link-state bookkeeping. Schedules the low-rate safety poll (MODE, and PEN the cycle after) for
        :meth:`spin_poll`; requests still unsent when the next read starts (no spin between the cycles, as
        in lock-step runs) go out first."""
        cfg = self.cfg
        if self._queued:
            self._send_queued()
        self._cycle += 1
        cyc = self._cycle
        self.n_cycles += 1
        t_req = self.clock()
        port = self.port
        w0 = port.wait_s
        rtt = self._collect_positions(cfg.reply_timeout_s)
        fresh = self._fresh
        replies = (fresh & 1) + (fresh >> 1 & 1) + (fresh >> 2 & 1) + (fresh >> 3 & 1)
        # Link state and safety polling
        if replies == 4:
            link = LinkState.OK
        elif replies:
            link = LinkState.PARTIAL
        else:
            link = LinkState.SILENT
        self.n_missing_replies += 4 - replies
        if link is LinkState.SILENT:
            self._silent += 1
            self.n_silent_cycles += 1
            if self._silent == cfg.silent_limit:
                self._events.append(DriverEvent(EventKind.REPLIES_LOST, cyc, self._silent))
            k = self._silent - cfg.silent_query_cycles
            if k >= 0 and k % 5 == 0:
                self._queued.append(self._get_mode)
        else:
            if self._silent >= cfg.silent_limit:
                self._events.append(DriverEvent(EventKind.REPLIES_RESTORED, cyc, self._silent))
            self._silent = 0
            if self.estop:  # pucks answer again: not in E-stop any more (safety poll will confirm the mode)
                self.estop = False
        poll = cfg.safety_poll_cycles
        if poll > 0:
            phase = cyc % poll
            if phase == 0:
                self._queued.append(self._get_mode)
            elif phase == 1 and cyc > 1:
                self._queued.append(self._get_pen)
        c = self._counts
        counts = (c[0], c[1], c[2], c[3])
        if self._events:
            events = tuple(self._events)
            self._events.clear()
        else:
            events = ()
        return JointReading(
            cycle=cyc,
            t=t_req,
            q=units.counts_to_joint(counts, self.cts),
            counts=counts,
            fresh=fresh,
            replies=replies,
            link=link,
            silent_cycles=self._silent,
            safety_mode=self.safety_mode,
            pen=self.pen,
            estop=self.estop,
            rtt_s=rtt,
            events=events,
            wait_s=port.wait_s - w0,
        )

    def set_idle(self) -> None:
        """SET MODE = 0 (idle) to group 4: the motor pucks ignore torques (a fault's safe state)."""
        self.set_property(ids.GROUP_WAM, int(MotorProp.MODE), int(MotorMode.IDLE), group=True)

    def wait_until_active(
        self,
        timeout_s: float,
        period_s: float = 0.002,
        on_cycle: Callable[[JointReading], None] | None = None,
    ) -> JointReading | None:
        """Cycle with zero torque every ``period_s`` until the safety puck reports ACTIVE (None: timeout)."""
        deadline = self.clock() + timeout_s
        while self.clock() < deadline:
            reading = self.cycle(ZERO_TORQUE)
            if on_cycle is not None:
                on_cycle(reading)
            if reading.safety_mode == SafetyMode.ACTIVE:
                return reading
            self.sleep(period_s)
        return None

    def drain_events(self) -> tuple[DriverEvent, ...]:
        """Events noticed outside :meth:`cycle` (e.g. during start-up)."""
        events = tuple(self._events)
        self._events.clear()
        return events
