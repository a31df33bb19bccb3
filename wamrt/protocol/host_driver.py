"""Host side of the WAM puck protocol: libbarrett's start-up sequence and the 6-frame control cycle.

Start-up (:meth:`HostDriver.startup`), frame for frame libbarrett's (``ProductManager`` constructor,
``waitForWam``, ``wakeAllPucks``, ``getWam4``; docs/real-wam.md lists what differs and why):

1. enumerate: GET STAT to ids 1..31, 1 ms apart; each responder's ROLE, VERS and STAT are read at once;
2. refuse what is not a usable 4-DOF WAM, by name: no safety puck, pucks 5-7 answering (a 7-DOF arm), a
   safety puck in its boot firmware (its STAT is read before its MODE: id 8 is LOCK there), safety firmware
   older than VERS 61, wrong ROLEs;
3. reload the safety limits from EEPROM (VL1, VL2, TL1, TL2: SET DEF = id, SET LOAD = id, GET STAT each);
4. wait for safety MODE idle (polled every 0.25 s; re-enumerate if pucks 1-4 were unpowered); GET ZERO;
5. wake the motor pucks in STAT 0 (SET STAT = 2, 10 ms apart, wait 1 s, GET STAT = 2, GET VERS, GET STAT);
   refuse motor firmware older than VERS 65;
6. per motor puck GET CTS, GET IPNM; SET MODE = 0 to group 4; GET ZERO;
7. if ZERO != 1: SET IFAULT = 5, SET P on each puck from the home pose, SET ZERO = 1;
8. SET IFAULT = 5 (zeroed or not, before the first cycle), one position read, GET MODE.

Every SET is DLC 6; only the limit reload's LOAD is followed by a GET STAT handshake, as in libbarrett.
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
    BOOT_TABLE,
    MIN_MOTOR_VERS,
    MIN_SAFETY_VERS,
    MOTOR_TABLE,
    ROLE_SAFETY,
    ROLE_TATER,
    SAFETY_LIMITS,
    SAFETY_TABLE,
    STAT_READY,
    STAT_RESET,
    VELOCITY_SCALE,
    BootProp,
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
    """After each enumeration GET STAT (libbarrett's ``tryGetProperty`` default)."""
    enumerate_settle_s: float = 0.02
    """After the last one, for late answers (libbarrett has none: a puck answering after 1 ms is missed)."""
    wake_spacing_s: float = 0.010
    """After each wake-up SET STAT = 2 (libbarrett's ``Puck::TURN_OFF_TIME``)."""
    wake_wait_s: float = 1.0
    """After the last one (``Puck::WAKE_UP_TIME``)."""
    safety_idle_timeout_s: float = 10.0
    safety_idle_poll_s: float = 0.25
    """Safety MODE poll while waiting for idle (``SafetyModule::waitForMode``'s default)."""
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
    firmware: dict[int, int] = field(default_factory=dict)
    """VERS of every node found (motor pucks: their main firmware's, after the wake-up)."""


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
        self.vl2_m_s = 0.0
        """The safety puck's velocity fault limit VL2 (m/s, elbow and tool; 0: none or unknown), read at
        start-up."""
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
        self._stat: dict[int, int] = {}
        """Last STAT each node reported (0: boot firmware, whose property list is another)."""
        self._enumerating = False
        self.found: dict[int, int] = {}
        """Nodes that answered the last enumeration -> their STAT then."""
        self.roles: dict[int, int] = {}
        """ROLE of every node found."""
        self.versions: dict[int, int] = {}
        """VERS of every node found (re-read after a wake-up)."""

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
        is_reply = parsed.group and parsed.to == ids.GROUP_PROPERTY
        if frm not in ids.ARM_NODES and not (is_reply and (self._enumerating or frm in self.found)):
            # Another node's traffic: one that never answered the enumeration, or not a property reply
            # (a 7-DOF arm's wrist positions, for example). Replies to the enumeration's GET STAT and the
            # reads that follow it are taken from every node, as libbarrett enumerates every responder.
            self._error("unknown_node", f"{arb_id:#x}")
            return
        if not is_reply:
            # (Position replies of the motor pucks were dispatched above, by id.)
            self._error("unexpected_id", f"{arb_id:#x}")
            return
        try:
            prop, value = codec.decode_reply(data)
        except ProtocolError as exc:
            self._error(exc.kind, f"{arb_id:#x} {data.hex()}: {exc}")
            return
        boot = self._stat.get(frm) == STAT_RESET
        table = BOOT_TABLE if boot else SAFETY_TABLE if frm == ids.SAFETY else MOTOR_TABLE
        if not table.known(prop):
            self._error("unknown_property", f"{arb_id:#x} prop {prop} ({table.name})")
            return
        if boot and prop >= BootProp.VALUE:
            # VALUE, LOCK, SAVE, LOAD: the host never asks for them; a puck in its boot firmware answering
            # id 8 answers LOCK, not MODE. Never taken for the main firmware's property of that id.
            self._error("boot_firmware_reply", f"{arb_id:#x} {BootProp(prop).name} = {value}")
            return
        if prop == MotorProp.STAT:
            self._stat[frm] = value
        self._replies[(frm, prop)] = value
        if frm == ids.SAFETY:
            self._on_safety(prop, value)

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
            self.pen = pen
            if old is None:
                # The session's first PEN (start-up does not read it, as libbarrett's does not) is the
                # baseline: a field still in fault from before (the E-stop's "other", which the safety board
                # keeps until the next activation) is not a new fault of this session.
                return
            for name, state in zip(PenState._fields, pen, strict=True):
                if state == FieldState.FAULT and getattr(old, name) != FieldState.FAULT:
                    self._events.append(DriverEvent(EventKind.SAFETY_FAULT, self._cycle, name))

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
        """libbarrett's ``ProductManager::enumerate``: GET STAT to ids 1..31, ``enumerate_wait_s`` apart;
        each responder's ROLE, VERS and STAT are read before the next id is asked. {node: STAT}.

        A STAT answer that comes later than the wait (a slow bus) is still taken, at the next id or after
        ``enumerate_settle_s``; libbarrett would miss that puck."""
        self._drain()
        for key in [k for k in self._replies if k[1] == MotorProp.STAT]:
            del self._replies[key]
        self.found = {}
        self._enumerating = True
        try:
            for node in range(ids.MIN_NODE, ids.MAX_NODE + 1):
                self._send(node, codec.encode_get(int(MotorProp.STAT)))
                self.sleep(self.cfg.enumerate_wait_s)
                self._drain()
                self._describe_responders()
            self.sleep(self.cfg.enumerate_settle_s)
            self._drain()
            self._describe_responders()
        finally:
            self._enumerating = False
        return dict(self.found)

    def _describe_responders(self) -> None:
        """ROLE, VERS, STAT of every node whose enumeration STAT answer has arrived (libbarrett's ``Puck``
        constructor: ``updateRole``, ``updateStatus``)."""
        new = sorted(n for (n, p) in self._replies if p == MotorProp.STAT and n not in self.found)
        for n in new:
            self.found[n] = self._replies.pop((n, int(MotorProp.STAT)))
            self.roles[n] = self.get_property(n, int(MotorProp.ROLE))
            self.versions[n] = self.get_property(n, int(MotorProp.VERS))
            self.found[n] = self.get_property(n, int(MotorProp.STAT))

    def _check_bus(self, found: dict[int, int]) -> None:
        """Refuse, by name, what is not a 4-DOF WAM this host can drive (nothing has been SET yet)."""
        if ids.SAFETY not in found:
            raise StartupError(f"no safety puck (id 10) on the bus (found {sorted(found)})")
        wrist = [n for n in (5, 6, 7) if n in found]
        if wrist:
            kind = "a 7-DOF WAM" if wrist == [5, 6, 7] else f"pucks {wrist} besides 1-4: not a 4-DOF WAM"
            raise StartupError(
                f"{kind} answers (found {sorted(found)}); this host drives a 4-DOF WAM only (pucks 1-4), "
                "refusing to start"
            )
        if found[ids.SAFETY] == STAT_RESET:
            raise StartupError(
                "the safety puck is in its boot firmware (STAT 0): it has no MODE there (id 8 is LOCK); "
                "power-cycle the WAM"
            )
        if found[ids.SAFETY] != STAT_READY:
            raise StartupError(f"the safety puck reports STAT {found[ids.SAFETY]}, not ready (2)")
        role = self.roles[ids.SAFETY] & 0x1F
        if role != ROLE_SAFETY:
            raise StartupError(f"node 10 has ROLE {role}, not the safety puck's ({ROLE_SAFETY})")
        vers = self.versions[ids.SAFETY]
        if vers < MIN_SAFETY_VERS:
            raise StartupError(
                f"safety puck firmware VERS {vers} is older than {MIN_SAFETY_VERS}: it numbers its "
                "properties differently (ZERO 55, PEN 85, VL2 91, IFAULT 100), which this host does not speak"
            )
        for n in ids.MOTOR_NODES:
            if n in found and self.roles[n] & 0x1F != ROLE_TATER:
                raise StartupError(f"node {n} has ROLE {self.roles[n] & 0x1F}, not a WAM motor puck's (0)")
        others = sorted(n for n in found if n not in ids.ARM_NODES)
        if others:
            log.info("host: nodes %s also on the bus (not part of a 4-DOF WAM; left alone)", others)

    def _reset_safety_limits(self) -> None:
        """libbarrett's ``SafetyModule::setDefaultSafetyLimits``: VL1, VL2, TL1, TL2 from EEPROM, so that
        limits an earlier program left (VL2 = 0: never fault) do not carry over."""
        for prop in SAFETY_LIMITS:
            self.set_property(ids.SAFETY, int(SafetyProp.DEF), int(prop), handshake=False)
            self.set_property(ids.SAFETY, int(SafetyProp.LOAD), int(prop))

    def _read_safety_mode(self) -> SafetyMode:
        value = self.get_property(ids.SAFETY, int(SafetyProp.MODE))
        try:
            return SafetyMode(value)
        except ValueError:
            raise StartupError(f"safety puck reports MODE {value}, not 0, 1 or 2") from None

    def _wake(self, pucks: list[int]) -> None:
        """libbarrett's ``Puck::wake``: SET STAT = 2 to each, ``wake_spacing_s`` apart, ``wake_wait_s``, then
        per puck GET STAT (must be 2), GET VERS, GET STAT."""
        for n in pucks:
            self.set_property(n, int(MotorProp.STAT), STAT_READY, handshake=False)
            self.sleep(self.cfg.wake_spacing_s)
        if pucks:
            self.sleep(self.cfg.wake_wait_s)
        for n in pucks:
            try:
                stat = self.get_property(n, int(MotorProp.STAT))
            except StartupError:
                raise StartupError(
                    f"puck {n} did not wake: no answer after {self.cfg.wake_wait_s} s"
                ) from None
            if stat != STAT_READY:
                raise StartupError(f"puck {n} did not wake: STAT {stat}")
            self.versions[n] = self.get_property(n, int(MotorProp.VERS))
            self.found[n] = self.get_property(n, int(MotorProp.STAT))

    def startup(self) -> StartupInfo:
        """libbarrett's start-up sequence (module docstring); raises :class:`StartupError`, naming the
        reason, if the arm is not a usable 4-DOF WAM."""
        t0 = self.clock()
        self._owed = 0  # a new session: no earlier request is awaited any more
        self._tentative = 0
        self.pen = None
        found = self.enumerate()
        self._check_bus(found)
        self._reset_safety_limits()
        deadline = t0 + self.cfg.safety_idle_timeout_s
        mode = self._read_safety_mode()
        while mode != SafetyMode.IDLE:
            if self.clock() > deadline:
                raise StartupError(f"safety puck not idle (MODE {mode.name}); press Shift-Idle")
            self.sleep(self.cfg.safety_idle_poll_s)
            mode = self._read_safety_mode()
        if not all(n in found for n in ids.MOTOR_NODES):  # pucks were unpowered (E-stop): look again
            found = self.enumerate()
            self._check_bus(found)
        missing = [n for n in ids.MOTOR_NODES if n not in found]
        if missing:
            raise StartupError(f"not a 4-DOF WAM: pucks {missing} do not answer (found {sorted(found)})")
        self.get_property(ids.SAFETY, int(SafetyProp.ZERO))  # libbarrett reads it here to prompt
        woken = tuple(n for n in ids.MOTOR_NODES if found[n] == STAT_RESET)
        self._wake(list(woken))
        for n in ids.MOTOR_NODES:
            if self.versions[n] < MIN_MOTOR_VERS:
                raise StartupError(
                    f"puck {n} firmware VERS {self.versions[n]} is older than {MIN_MOTOR_VERS}: its property "
                    "ids differ from the ones this host uses (CTS, PIDX, IPNM)"
                )
        # Units, per puck (libbarrett's MotorPuck::setPuck)
        cts = [0, 0, 0, 0]
        ipnm = [0.0, 0.0, 0.0, 0.0]
        for n in ids.MOTOR_NODES:
            cts[n - 1] = self.get_property(n, int(MotorProp.CTS))
            ipnm[n - 1] = float(self.get_property(n, int(MotorProp.IPNM)))
        if min(cts) <= 0 or min(ipnm) <= 0:
            raise StartupError(f"bad CTS {tuple(cts)} or IPNM {tuple(ipnm)}")
        self.cts = (cts[0], cts[1], cts[2], cts[3])
        self.ipnm = (ipnm[0], ipnm[1], ipnm[2], ipnm[3])
        self.set_property(ids.GROUP_WAM, int(MotorProp.MODE), int(MotorMode.IDLE), group=True)
        # Zero (libbarrett's LowLevelWam::definePosition; no zero-compensation: wam4 has no "zeroangle")
        zeroed = False
        if self.get_property(ids.SAFETY, int(SafetyProp.ZERO)) != 1:
            log.warning(
                "host: the WAM is not zeroed (safety ZERO != 1): defining the present pose as home %s rad; "
                "the arm must rest there",
                self.cfg.home,
            )
            self.set_property(ids.SAFETY, int(SafetyProp.IFAULT), self.cfg.ifault, handshake=False)
            home_counts = units.joint_to_counts(self.cfg.home, self.cts)
            for n in ids.MOTOR_NODES:
                self.set_property(n, int(MotorProp.P), home_counts[n - 1], handshake=False)
            self.set_property(ids.SAFETY, int(SafetyProp.ZERO), 1, handshake=False)
            zeroed = True
        # "Prevent velocity faults on startup due to WAM motion while no program was running": always.
        self.set_property(ids.SAFETY, int(SafetyProp.IFAULT), self.cfg.ifault, handshake=False)
        # A puck that reported STAT ready must also answer GET P: one that rebooted into its boot firmware
        # since (power lost and back) answers neither, and the arm would fault at once. Failing here lets
        # the caller retry the whole start-up, which wakes it again.
        fresh = self._read_positions()
        if fresh != 0xF:
            silent = [n for n in ids.MOTOR_NODES if not fresh >> (n - 1) & 1]
            raise StartupError(f"pucks {silent} do not answer GET P after start-up")
        self.safety_mode = self._read_safety_mode()
        self.estop = self.safety_mode == SafetyMode.ESTOP
        # Beyond libbarrett's start-up (after it, so its frame-for-frame trace is unchanged): the velocity
        # fault limit now in force, which the daemon's task keeps below.
        vl2 = self.try_get(ids.SAFETY, int(SafetyProp.VL2), self.cfg.property_timeout_s)
        self.vl2_m_s = vl2 / VELOCITY_SCALE if vl2 is not None and vl2 > 0 else 0.0
        if vl2 is None:
            log.warning("host: the safety puck did not report VL2; the task's speed is not bounded by it")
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
            firmware={n: self.versions[n] for n in sorted(found)},
        )

    def request_estop(self) -> None:
        """SET MODE = 0 (E-stop) on the safety puck, as libbarrett's ``SafetyModule::setMode`` does: the
        motor pucks lose power. Only the operator can leave E-stop (the module ignores a host's E-stop ->
        idle)."""
        self.set_property(ids.SAFETY, int(SafetyProp.MODE), int(SafetyMode.ESTOP), handshake=False)

    def request_idle(self) -> None:
        """SET MODE = 1 (idle) on the safety puck (``SafetyModule::setMode(IDLE)``): active -> idle, the
        motor pucks ignore torques and brake."""
        self.set_property(ids.SAFETY, int(SafetyProp.MODE), int(SafetyMode.IDLE), handshake=False)

    def request_active(self) -> None:
        """SET MODE = 2 (active) on the safety puck. libbarrett's safety module ignores a host's idle ->
        active (the operator activates on the pendant); the caller learns the outcome from the next MODE
        poll."""
        self.set_property(ids.SAFETY, int(SafetyProp.MODE), int(SafetyMode.ACTIVE), handshake=False)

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
