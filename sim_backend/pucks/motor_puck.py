"""Emulated WAM motor puck (ids 1-4, firmware VERS 175).

State machine:

- powered off (E-stop): silent, ignores everything;
- STAT 0 (boot/monitor firmware, after power-up): answers GET of VERS/ROLE/SN/ID/ERROR/STAT/ADDR only,
  wakes on SET STAT = 2 and is silent for :data:`WAKE_SILENCE_S` while it switches firmware;
- STAT 2 (main firmware): answers GET on its id and groups 0, 1, 4 (P to group 3, DLC 3; everything else
  to group 6), takes SETs, applies packed torques from group 1 (slot PIDX) only in MODE 2, clamped to MT.

Position: ``P = joint_to_counts(q_true)[n-1] + offset`` (32-bit inside the puck, low 22 bits on the wire);
SET P redefines the offset so that the current position reads the value set.
"""

from __future__ import annotations

from collections.abc import Callable

from sim_backend.pucks.bus_node import BusNode, Emit
from wamrt.protocol import codec, ids, units
from wamrt.protocol.errors import UnknownPropertyError, ValueRangeError
from wamrt.protocol.properties import (
    BOOT_TABLE,
    MONITOR_VERS,
    MOTOR_TABLE,
    MOTOR_VERS,
    ROLE_MAG_ENCODER,
    ROLE_TATER,
    STAT_READY,
    STAT_RESET,
    MotorMode,
    MotorProp,
    PropertyTable,
)

WAKE_SILENCE_S = 0.010
"""A waking puck is silent this long (its transceiver drops off the bus while it switches firmware)."""

CountsSource = Callable[[], units.Int4]
"""Raw (unzeroed) encoder counts of all four motors, from the plant's true joint positions."""


class MotorPuck(BusNode):
    """One motor puck; ``counts`` gives raw motor counts of all four motors (index ``node - 1`` is ours)."""

    def __init__(self, node: int, emit: Emit, counts: CountsSource, boot_offset: int = 0) -> None:
        super().__init__(node, ids.MOTOR_GROUPS, emit)
        self.index = node - 1
        self.counts = counts
        self.offset = boot_offset
        self.powered = True
        self.wake_at: float | None = None
        self.torque = 0
        """Applied torque, puck units (after MODE gating and MT clamp)."""
        self.commanded = 0
        """Last commanded torque of our slot, puck units (before gating and clamp)."""
        self.props = {
            int(MotorProp.ROLE): ROLE_TATER | ROLE_MAG_ENCODER,
            int(MotorProp.SN): 1000 + node,
            int(MotorProp.ID): node,
            int(MotorProp.GRPA): 0,
            int(MotorProp.GRPB): 1,
            int(MotorProp.GRPC): 4,
            int(MotorProp.MT): units.DEFAULT_MT[self.index],
            int(MotorProp.CTS): units.DEFAULT_CTS,
            int(MotorProp.PIDX): node,
            int(MotorProp.JIDX): node,
            int(MotorProp.IPNM): int(units.DEFAULT_IPNM),
            int(MotorProp.TSTOP): 0,
        }
        self.reset()

    # --- power and firmware ----------------------------------------------------------------------------

    def reset(self) -> None:
        """Power-up: boot firmware, MODE idle, no torque."""
        self.props[int(MotorProp.STAT)] = STAT_RESET
        self.props[int(MotorProp.VERS)] = MONITOR_VERS
        self.props[int(MotorProp.MODE)] = int(MotorMode.IDLE)
        self.wake_at = None
        self.torque = 0
        self.commanded = 0

    def set_powered(self, powered: bool) -> None:
        """E-stop removes motor power (the puck goes silent); power returning reboots it in STAT 0."""
        if powered and not self.powered:
            self.reset()
        if not powered:
            self.torque = 0
            self.props[int(MotorProp.MODE)] = int(MotorMode.IDLE)
        self.powered = powered

    def force_mode(self, mode: MotorMode) -> None:
        """The safety puck sets MODE (2 on activate, 0 on idle/fault); only a woken puck changes."""
        if self.stat == STAT_READY:
            self.props[int(MotorProp.MODE)] = int(mode)
            if mode != MotorMode.TORQUE:
                self.torque = 0

    @property
    def stat(self) -> int:
        """STAT property (0 boot firmware, 2 ready)."""
        return self.props[int(MotorProp.STAT)]

    @property
    def mode(self) -> int:
        """MODE property."""
        return self.props[int(MotorProp.MODE)]

    def tick(self, now: float) -> None:
        """Finish waking once the silence is over."""
        if self.wake_at is not None and now >= self.wake_at:
            self.wake_at = None
            self.props[int(MotorProp.STAT)] = STAT_READY
            self.props[int(MotorProp.VERS)] = MOTOR_VERS

    def table(self) -> PropertyTable:
        return BOOT_TABLE if self.stat == STAT_RESET else MOTOR_TABLE

    # --- position --------------------------------------------------------------------------------------

    def position(self) -> int:
        """Current P (counts, 32-bit inside the puck)."""
        return self.counts()[self.index] + self.offset

    def read_property(self, prop: int) -> int:
        if prop == MotorProp.P:
            return self.position()
        return self.props.get(prop, 0)

    # --- frames ----------------------------------------------------------------------------------------

    def handle(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        if not self.powered:
            return
        self.tick(now)
        if self.wake_at is not None:
            return  # switching firmware: off the bus
        if parsed.group and parsed.to == ids.GROUP_TORQUE_LOWER and len(data) == codec.TORQUE_DLC:
            self._handle_torques(data)
            return
        frame = codec.decode_property(data)
        if frame.is_set:
            assert frame.value is not None
            self.note_set_length(data)
            self._handle_set(frame.prop, frame.value, now)
        elif frame.prop == MotorProp.P and self.stat == STAT_READY:
            self.emit(
                ids.position_reply_id(self.node), codec.encode_position(codec.wrap_position(self.position()))
            )
        else:
            self.reply_property(frame.prop)

    def _handle_torques(self, data: bytes) -> None:
        slots = codec.decode_torques(data)
        if self.stat != STAT_READY:
            return
        pidx = self.props[int(MotorProp.PIDX)]
        if not 1 <= pidx <= 4:
            return
        self._apply_torque(slots[pidx - 1])

    def _apply_torque(self, value: int) -> None:
        self.commanded = value
        if self.mode == MotorMode.TORQUE:
            mt = self.props[int(MotorProp.MT)]
            self.torque = max(-mt, min(mt, value))
        else:
            self.torque = 0

    def _handle_set(self, prop: int, value: int, now: float) -> None:
        if self.stat == STAT_RESET:
            if prop == MotorProp.STAT and value == STAT_READY:
                self.wake_at = now + WAKE_SILENCE_S
            elif not BOOT_TABLE.known(prop):
                raise UnknownPropertyError(f"boot firmware has no property {prop}")
            return
        if not MOTOR_TABLE.known(prop):
            raise UnknownPropertyError(f"motor table has no property {prop}")
        if MOTOR_TABLE.width(prop) == 16 and not codec.INT16_MIN <= value <= codec.INT16_MAX:
            raise ValueRangeError(f"32-bit value {value} for 16-bit property {prop}")
        if prop == MotorProp.P:
            self.offset = value - self.counts()[self.index]
        elif prop == MotorProp.T:
            self._apply_torque(value)
        elif prop == MotorProp.STAT:
            if value == STAT_RESET:
                self.reset()
        elif prop == MotorProp.MODE:
            # Only the safety system may enable torque; a host may idle the puck.
            if value == MotorMode.IDLE:
                self.props[prop] = value
                self.torque = 0
        else:
            self.props[prop] = value
