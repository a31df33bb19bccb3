"""Emulated WAM safety puck (id 10, firmware VERS 61, groups 1, 2, 3, STAT 2 from power-up).

MODE state machine, driven by the pendant (:meth:`SafetyPuck.press`) and by faults:

    E-stop (0) --release--> idle (1) --activate--> active (2)
    active --idle button / velocity, torque or heartbeat fault--> idle
    any --estop button, or speed still above VL2 0.5 s after a velocity fault--> E-stop

Faults (latched in PEN until the next activate):

- velocity: elbow or tool Cartesian speed above VL2 (Q4.12 m/s; 0 = off) -> idle; above VL1 -> warning;
  IFAULT > 0 skips that many velocity faults (each excursion above VL2 counts once);
- torque: any commanded puck torque in a packed-torque frame (group 1) above TL2 -> idle;
  above TL1 -> warning;
- heartbeat: while active, position replies on group 3 are the heartbeat; if none is heard for
  :data:`HEARTBEAT_TIMEOUT_S` (50 ms = 25 cycles at 500 Hz; the real value is undocumented) -> idle.

The host cannot raise the mode: SET MODE from the host is only honoured as active -> idle.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_backend.pucks.bus_node import BusNode, Emit
from wamrt.protocol import codec, ids
from wamrt.protocol.codec import FieldState, PenState
from wamrt.protocol.errors import UnknownPropertyError, ValueRangeError
from wamrt.protocol.properties import (
    DEFAULT_TL1,
    DEFAULT_TL2,
    DEFAULT_VL1,
    DEFAULT_VL2,
    ROLE_SAFETY,
    SAFETY_TABLE,
    SAFETY_VERS,
    STAT_READY,
    VELOCITY_SCALE,
    PropertyTable,
    SafetyMode,
    SafetyProp,
)

HEARTBEAT_TIMEOUT_S = 0.050
"""Position traffic silent this long while active -> heartbeat fault (chosen; undocumented on real WAMs)."""
VELOCITY_ESTOP_DELAY_S = 0.5
"""Speed still above VL2 this long after a velocity fault -> E-stop."""
BUTTONS = ("activate", "idle", "estop", "release")

ModeListener = Callable[[SafetyMode, SafetyMode], None]
"""Called with (old, new) on every MODE change."""

# PEN bits 16-31: lights and buttons (LB safety_module.cpp; GLB47).
_PEN_IDLE_LIGHT = 1 << 24
_PEN_ACTIVE_LIGHT = 1 << 25
_PEN_BUTTONS_NONE = 0b11 << 26


class SafetyPuck(BusNode):
    """The safety module: MODE, PEN, limits and the fault checks."""

    def __init__(self, emit: Emit, on_mode_change: ModeListener | None = None) -> None:
        super().__init__(ids.SAFETY, ids.SAFETY_GROUPS, emit)
        self.on_mode_change = on_mode_change
        self.props = {
            int(SafetyProp.VERS): SAFETY_VERS,
            int(SafetyProp.ROLE): ROLE_SAFETY,
            int(SafetyProp.SN): 2010,
            int(SafetyProp.ID): ids.SAFETY,
            int(SafetyProp.STAT): STAT_READY,
            int(SafetyProp.MODE): int(SafetyMode.IDLE),
            int(SafetyProp.GRPA): 1,
            int(SafetyProp.GRPB): 2,
            int(SafetyProp.GRPC): 3,
            int(SafetyProp.ZERO): 0,
            int(SafetyProp.VL1): DEFAULT_VL1,
            int(SafetyProp.VL2): DEFAULT_VL2,
            int(SafetyProp.TL1): DEFAULT_TL1,
            int(SafetyProp.TL2): DEFAULT_TL2,
            int(SafetyProp.VOLTL1): 36,
            int(SafetyProp.VOLTL2): 30,
            int(SafetyProp.VOLTH1): 54,
            int(SafetyProp.VOLTH2): 57,
            int(SafetyProp.IFAULT): 0,
        }
        self.fields: dict[str, FieldState] = dict.fromkeys(PenState._fields, FieldState.SAFE)
        self.last_heartbeat: float | None = None
        self.velocity_fault_at: float | None = None
        self.above_vl2 = False
        self.estop_latched = False
        self.faults: list[str] = []
        """History of faults, e.g. ``"torque"``, ``"velocity"``, ``"heartbeat"``, ``"velocity-estop"``."""

    # --- state -----------------------------------------------------------------------------------------

    @property
    def mode(self) -> SafetyMode:
        """Current MODE."""
        return SafetyMode(self.props[int(SafetyProp.MODE)])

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
        if self.mode == SafetyMode.ESTOP:
            return
        speed = max(elbow_speed, tool_speed)
        vl1 = self.props[int(SafetyProp.VL1)] / VELOCITY_SCALE
        vl2 = self.props[int(SafetyProp.VL2)] / VELOCITY_SCALE
        above = vl2 > 0 and speed > vl2
        if above and not self.above_vl2:  # a new excursion above VL2
            if self.props[int(SafetyProp.IFAULT)] > 0:
                self.props[int(SafetyProp.IFAULT)] -= 1
            else:
                self.velocity_fault_at = now
                self._fault("velocity", now)
        self.above_vl2 = above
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

    # --- frames ----------------------------------------------------------------------------------------

    def table(self) -> PropertyTable:
        return SAFETY_TABLE

    def read_property(self, prop: int) -> int:
        if prop == SafetyProp.PEN:
            return self.pen()
        return self.props.get(prop, 0)

    def handle(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        if parsed.group:
            if parsed.to == ids.GROUP_POSITION:
                if parsed.from_node in ids.MOTOR_NODES:
                    self.last_heartbeat = now
            elif parsed.to == ids.GROUP_TORQUE_LOWER and len(data) == codec.TORQUE_DLC:
                self._check_torques(codec.decode_torques(data), now)
            elif parsed.to == ids.GROUP_TORQUE_LOWER:
                self._handle_property(data, now)
            return  # group 2 (wrist torques) does not exist on a 4-DOF arm
        self._handle_property(data, now)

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
            if value == SafetyMode.IDLE and self.mode == SafetyMode.ACTIVE:
                self._set_mode(SafetyMode.IDLE, now)
        elif prop not in (SafetyProp.PEN, SafetyProp.STAT, SafetyProp.VERS, SafetyProp.ROLE, SafetyProp.ID):
            self.props[prop] = value
