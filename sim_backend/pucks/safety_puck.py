"""Emulated WAM safety puck (id 10, firmware VERS 61, groups 1, 2, 3, STAT 2 from power-up).

MODE state machine, driven by the pendant (:meth:`SafetyPuck.press`), by faults and by the host:

    E-stop (0) --release--> idle (1) --activate--> active (2)
    active --idle button / velocity, torque or heartbeat fault / host SET MODE = 1--> idle
    any --estop button, host SET MODE = 0, or speed still above VL2 0.5 s after a velocity fault--> E-stop

The host may E-stop the arm (SET MODE 0) and idle it; it cannot go E-stop -> idle or idle -> active
(libbarrett's ``SafetyModule::setMode``: "the SafetyModule will ignore requests to move from ESTOP to IDLE,
or from IDLE to ACTIVE"): such requests are ignored and counted (``refused_mode_sets``).

Faults (latched in PEN until the next activate):

- velocity: elbow or tool Cartesian speed above VL2 (Q4.12 m/s; 0 = off) -> idle; above VL1 -> warning.
  IFAULT masks velocity faults for a window of that many velocity samples, then expires (libbarrett sets it
  to ``VELOCITY_FAULT_HISTORY_BUFFER_SIZE`` = 5 before its first cycle, "to prevent velocity faults on
  startup due to WAM motion while no program was running"). A sample is one set of position replies heard
  from every motor puck (one control cycle); each decrements IFAULT until it is 0. An excursion above VL2
  that outlasts the window faults at the first check after it;
- torque: any commanded puck torque in a packed-torque frame (group 1, or 2 on a 7-DOF arm) above TL2 ->
  idle; above TL1 -> warning;
- heartbeat: while active, position replies on group 3 are the heartbeat; if none is heard for
  :data:`HEARTBEAT_TIMEOUT_S` (50 ms = 25 cycles at 500 Hz; the real value is undocumented) -> idle.

Limits and EEPROM: VL1, VL2, TL1, TL2 and the voltage limits start from :attr:`SafetyPuck.eeprom` (the
firmware defaults until a SAVE). ``SET DEF = id`` sets property ``id`` to its firmware default, ``SET LOAD =
id`` loads it from EEPROM, ``SET SAVE = id`` stores it (``-1``: every storable property): libbarrett's
start-up reloads VL1, VL2, TL1 and TL2 so (DEF, then LOAD and a GET STAT each).

``boot_firmware=True`` starts the puck in its boot firmware (STAT 0), where it answers only libbarrett's
``PL_Monitor`` list (id 8 is LOCK, not MODE) and runs no safety logic: a host must read STAT first and
refuse. SET STAT = 2 would wake it (no Barrett host does that to the safety puck).
"""

from __future__ import annotations

from collections.abc import Callable

from sim_backend.pucks.bus_node import BusNode, Emit
from wamrt.protocol import codec, ids
from wamrt.protocol.codec import FieldState, PenState
from wamrt.protocol.errors import UnknownPropertyError, ValueRangeError
from wamrt.protocol.properties import (
    BOOT_TABLE,
    MONITOR_VERS,
    ROLE_SAFETY,
    SAFETY_EEPROM_DEFAULTS,
    SAFETY_TABLE,
    SAFETY_VERS,
    STAT_READY,
    STAT_RESET,
    VELOCITY_SCALE,
    BootProp,
    PropertyTable,
    SafetyMode,
    SafetyProp,
)

HEARTBEAT_TIMEOUT_S = 0.050
"""Position traffic silent this long while active -> heartbeat fault (chosen; undocumented on real WAMs)."""
VELOCITY_ESTOP_DELAY_S = 0.5
"""Speed still above VL2 this long after a velocity fault -> E-stop."""
BUTTONS = ("activate", "idle", "estop", "release")
BOOT_LOCK = 1
"""LOCK (id 8) in the boot firmware: undocumented; 1 reads as "idle" to a host that takes it for MODE."""

ModeListener = Callable[[SafetyMode, SafetyMode], None]
"""Called with (old, new) on every MODE change."""

# PEN bits 16-31: lights and buttons (LB safety_module.cpp; GLB47).
_PEN_IDLE_LIGHT = 1 << 24
_PEN_ACTIVE_LIGHT = 1 << 25
_PEN_BUTTONS_NONE = 0b11 << 26
_READ_ONLY = frozenset(
    int(p) for p in (SafetyProp.PEN, SafetyProp.STAT, SafetyProp.VERS, SafetyProp.ROLE, SafetyProp.ID)
)
_EEPROM_COMMANDS = frozenset(int(p) for p in (SafetyProp.SAVE, SafetyProp.LOAD, SafetyProp.DEF))


class SafetyPuck(BusNode):
    """The safety module: MODE, PEN, limits and the fault checks."""

    def __init__(
        self,
        emit: Emit,
        on_mode_change: ModeListener | None = None,
        *,
        vers: int = SAFETY_VERS,
        boot_firmware: bool = False,
        motor_nodes: tuple[int, ...] = ids.MOTOR_NODES,
    ) -> None:
        super().__init__(ids.SAFETY, ids.SAFETY_GROUPS, emit)
        self.on_mode_change = on_mode_change
        self.main_vers = vers
        """The VERS the main firmware reports (the property ids are those of VERS 61 whatever it says)."""
        self.eeprom: dict[int, int] = dict(SAFETY_EEPROM_DEFAULTS)
        """Stored values of the storable properties (SAVE writes, LOAD reads); firmware defaults at first."""
        self.props = {
            int(SafetyProp.VERS): MONITOR_VERS if boot_firmware else vers,
            int(SafetyProp.ROLE): ROLE_SAFETY,
            int(SafetyProp.SN): 2010,
            int(SafetyProp.ID): ids.SAFETY,
            int(SafetyProp.STAT): STAT_RESET if boot_firmware else STAT_READY,
            int(SafetyProp.MODE): int(SafetyMode.IDLE),
            int(SafetyProp.GRPA): 1,
            int(SafetyProp.GRPB): 2,
            int(SafetyProp.GRPC): 3,
            int(SafetyProp.ZERO): 0,
            int(SafetyProp.IFAULT): 0,
            **self.eeprom,
        }
        self.boot_props: dict[int, int] = {
            int(BootProp.VALUE): 0,
            int(BootProp.LOCK): BOOT_LOCK,
            int(BootProp.SAVE): 0,
            int(BootProp.LOAD): 0,
        }
        """Boot-firmware-only properties (ids 7-10), answered while STAT is 0."""
        self.fields: dict[str, FieldState] = dict.fromkeys(PenState._fields, FieldState.SAFE)
        self.last_heartbeat: float | None = None
        self.velocity_fault_at: float | None = None
        self.above_vl2 = False
        self.estop_latched = False
        self.faults: list[str] = []
        """History of faults, e.g. ``"torque"``, ``"velocity"``, ``"heartbeat"``, ``"velocity-estop"``,
        ``"host-estop"``."""
        self._motor_bits = {n: 1 << i for i, n in enumerate(motor_nodes)}
        self._all_heard = (1 << len(motor_nodes)) - 1
        self._heard = 0
        self.velocity_samples = 0
        """Sets of position replies heard from every motor puck (the samples IFAULT counts down)."""
        self.refused_mode_sets = 0
        """Host SETs of MODE the module ignores (E-stop -> idle, idle -> active, unknown values)."""

    # --- state -----------------------------------------------------------------------------------------

    @property
    def mode(self) -> SafetyMode:
        """Current MODE."""
        return SafetyMode(self.props[int(SafetyProp.MODE)])

    @property
    def stat(self) -> int:
        """STAT (0: boot firmware, 2: main firmware)."""
        return self.props[int(SafetyProp.STAT)]

    @property
    def ifault(self) -> int:
        """Velocity samples left in the IFAULT window."""
        return self.props[int(SafetyProp.IFAULT)]

    def _set_mode(self, new: SafetyMode, now: float) -> None:
        old = self.mode
        if new == old:
            return
        self.props[int(SafetyProp.MODE)] = int(new)
        if new == SafetyMode.ACTIVE:
            self.last_heartbeat = now
        if self.on_mode_change is not None:
            self.on_mode_change(old, new)

    def _fault(self, field: str, now: float) -> None:
        self.fields[field] = FieldState.FAULT
        self.faults.append(field)
        if self.mode == SafetyMode.ACTIVE:
            self._set_mode(SafetyMode.IDLE, now)

    def pen(self) -> int:
        """PEN: five one-hot fields plus lights and button bits."""
        upper = 0
        if self.mode == SafetyMode.IDLE:
            upper |= _PEN_IDLE_LIGHT >> 16
        if self.mode == SafetyMode.ACTIVE:
            upper |= _PEN_ACTIVE_LIGHT >> 16
        if not self.estop_latched:
            upper |= _PEN_BUTTONS_NONE >> 16
        return codec.encode_pen(PenState(**self.fields), upper)

    def pen_state(self) -> PenState:
        """The five PEN fields."""
        return PenState(**self.fields)

    def press(self, button: str, now: float) -> None:
        """Pendant: ``activate`` (Shift-Activate), ``idle`` (Shift-Idle), ``estop``, ``release``."""
        if button not in BUTTONS:
            raise ValueError(f"unknown pendant button {button!r}; one of {BUTTONS}")
        mode = self.mode
        if button == "estop":
            self.estop_latched = True
            self.fields["other"] = FieldState.FAULT
            self._set_mode(SafetyMode.ESTOP, now)
        elif button == "release":
            if mode == SafetyMode.ESTOP:
                self.estop_latched = False
                self.velocity_fault_at = None
                self._set_mode(SafetyMode.IDLE, now)
        elif button == "idle":
            if mode == SafetyMode.ACTIVE:
                self._set_mode(SafetyMode.IDLE, now)
        elif mode == SafetyMode.IDLE:  # activate: the arm must be idled first
            self.fields = dict.fromkeys(PenState._fields, FieldState.SAFE)
            self.velocity_fault_at = None
            self._set_mode(SafetyMode.ACTIVE, now)

    # --- periodic checks -------------------------------------------------------------------------------

    def tick(self, now: float, elbow_speed: float, tool_speed: float) -> None:
        """Velocity and heartbeat checks at emulator time ``now`` (s); speeds in m/s."""
        if self.mode == SafetyMode.ESTOP or self.stat != STAT_READY:
            return
        speed = max(elbow_speed, tool_speed)
        vl1 = self.props[int(SafetyProp.VL1)] / VELOCITY_SCALE
        vl2 = self.props[int(SafetyProp.VL2)] / VELOCITY_SCALE
        above = vl2 > 0 and speed > vl2
        if not above:
            self.above_vl2 = False
        elif not self.above_vl2 and self.ifault == 0:  # a new excursion above VL2, outside the window
            self.above_vl2 = True
            self.velocity_fault_at = now
            self._fault("velocity", now)
        if self.velocity_fault_at is not None:
            if not above:
                self.velocity_fault_at = None
            elif now - self.velocity_fault_at >= VELOCITY_ESTOP_DELAY_S:
                self.velocity_fault_at = None
                self.faults.append("velocity-estop")
                self._set_mode(SafetyMode.ESTOP, now)
                return
        if self.fields["velocity"] != FieldState.FAULT:
            self.fields["velocity"] = FieldState.WARN if vl1 > 0 and speed > vl1 else FieldState.SAFE
        if (
            self.mode == SafetyMode.ACTIVE
            and self.last_heartbeat is not None
            and now - self.last_heartbeat > HEARTBEAT_TIMEOUT_S
        ):
            self._fault("heartbeat", now)

    def _position_heard(self, node: int, now: float) -> None:
        bit = self._motor_bits.get(node)
        if bit is None:
            return
        self.last_heartbeat = now
        self._heard |= bit
        if self._heard == self._all_heard:  # one velocity sample
            self._heard = 0
            self.velocity_samples += 1
            if self.ifault > 0:
                self.props[int(SafetyProp.IFAULT)] -= 1

    # --- frames ----------------------------------------------------------------------------------------

    def table(self) -> PropertyTable:
        return BOOT_TABLE if self.stat == STAT_RESET else SAFETY_TABLE

    def read_property(self, prop: int) -> int:
        if self.stat == STAT_RESET and prop in self.boot_props:
            return self.boot_props[prop]
        if prop == SafetyProp.PEN:
            return self.pen()
        return self.props.get(prop, 0)

    def handle(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        if self.stat != STAT_READY:
            if not parsed.group:
                self._handle_boot_property(data)
            return  # the boot firmware runs no safety logic and answers no group
        if parsed.group:
            if parsed.to == ids.GROUP_POSITION:
                self._position_heard(parsed.from_node, now)
            elif (
                parsed.to in (ids.GROUP_TORQUE_LOWER, ids.GROUP_TORQUE_UPPER)
                and len(data) == codec.TORQUE_DLC
            ):
                self._check_torques(codec.decode_torques(data), now)
            elif parsed.to == ids.GROUP_TORQUE_LOWER:
                self._handle_property(data, now)
            return
        self._handle_property(data, now)

    def _handle_boot_property(self, data: bytes) -> None:
        frame = codec.decode_property(data)
        if not frame.is_set:
            self.reply_property(frame.prop)
            return
        assert frame.value is not None
        self.note_set_length(data)
        if not BOOT_TABLE.known(frame.prop):
            raise UnknownPropertyError(f"boot firmware has no property {frame.prop}")
        if frame.prop == BootProp.STAT and frame.value == STAT_READY:
            self.props[int(SafetyProp.STAT)] = STAT_READY
            self.props[int(SafetyProp.VERS)] = self.main_vers
        else:
            self.errors.count("boot_firmware_set", f"SET {BootProp(frame.prop).name} = {frame.value} ignored")

    def _check_torques(self, slots: tuple[int, int, int, int], now: float) -> None:
        if self.mode == SafetyMode.ESTOP:
            return
        peak = max(abs(slots[0]), abs(slots[1]), abs(slots[2]), abs(slots[3]))
        tl1 = self.props[int(SafetyProp.TL1)]
        tl2 = self.props[int(SafetyProp.TL2)]
        if tl2 > 0 and peak > tl2:
            self._fault("torque", now)
        elif self.fields["torque"] != FieldState.FAULT:
            self.fields["torque"] = FieldState.WARN if tl1 > 0 and peak > tl1 else FieldState.SAFE

    def _handle_property(self, data: bytes, now: float) -> None:
        frame = codec.decode_property(data)
        if not frame.is_set:
            self.reply_property(frame.prop)
            return
        assert frame.value is not None
        self.note_set_length(data)
        prop, value = frame.prop, frame.value
        if not SAFETY_TABLE.known(prop):
            raise UnknownPropertyError(f"safety table has no property {prop}")
        if SAFETY_TABLE.width(prop) == 16 and not codec.INT16_MIN <= value <= codec.INT16_MAX:
            raise ValueRangeError(f"32-bit value {value} for 16-bit property {prop}")
        if prop == SafetyProp.MODE:
            self._host_mode(value, now)
        elif prop in _EEPROM_COMMANDS:
            self._eeprom_command(prop, value)
        elif prop not in _READ_ONLY:
            self.props[prop] = value

    def _host_mode(self, value: int, now: float) -> None:
        mode = self.mode
        if value == SafetyMode.ESTOP:
            if mode != SafetyMode.ESTOP:
                self.fields["other"] = FieldState.FAULT
                self.faults.append("host-estop")
                self._set_mode(SafetyMode.ESTOP, now)
        elif value == SafetyMode.IDLE and mode == SafetyMode.ACTIVE:
            self._set_mode(SafetyMode.IDLE, now)
        elif value != mode:  # E-stop -> idle, idle -> active, or not a mode: the module ignores it
            self.refused_mode_sets += 1

    def _eeprom_command(self, command: int, target: int) -> None:
        """SET SAVE / LOAD / DEF = ``target`` (a storable property's id, or -1 for all of them)."""
        if target == -1:
            targets = list(self.eeprom)
        elif target in SAFETY_EEPROM_DEFAULTS:
            targets = [target]
        elif SAFETY_TABLE.known(target):
            return  # not a stored property: nothing to do
        else:
            raise UnknownPropertyError(f"SET {SafetyProp(command).name} of unknown property {target}")
        for t in targets:
            if command == SafetyProp.SAVE:
                self.eeprom[t] = self.props[t]
            elif command == SafetyProp.LOAD:
                self.props[t] = self.eeprom[t]
            else:
                self.props[t] = SAFETY_EEPROM_DEFAULTS[t]
