"""Emulated WAM motor puck (ids 1-4, and 5-7 on a 7-DOF arm; main firmware VERS 175 by default).

State machine:

- powered off (E-stop): silent, ignores everything;
- STAT 0 (boot/monitor firmware, after power-up): answers GET of its property list only (libbarrett's
  ``PL_Monitor``: VERS, ROLE, SN, ID, ERROR, STAT, ADDR, VALUE 7, LOCK 8, SAVE 9, LOAD 10; id 8 is LOCK
  here, not MODE), wakes on SET STAT = 2 and is silent for :data:`WAKE_SILENCE_S` while it switches
  firmware; any other SET is ignored and counted (``boot_firmware_set``);
- STAT 2 (main firmware): answers GET on its id and groups (P to group 3, DLC 3, or DLC 6 with a joint
  encoder; everything else to group 6), takes SETs, applies packed torques from its torque group (GRPB:
  1 for pucks 1-4, 2 for 5-7; slot PIDX) only in MODE 2, clamped to MT.

Position: ``P = counts() + offset`` (32-bit inside the puck, low 22 bits on the wire); SET P redefines the
offset so that the current position reads the value set. With a joint encoder (ROLE option 0x4000) the
reply carries the joint encoder's counts in bytes 3-5, in the same packing.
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
    ROLE_JOINT_ENCODER,
    ROLE_MAG_ENCODER,
    ROLE_TATER,
    STAT_READY,
    STAT_RESET,
    BootProp,
    MotorMode,
    MotorProp,
    PropertyTable,
)

WAKE_SILENCE_S = 0.010
"""A waking puck is silent this long (its transceiver drops off the bus while it switches firmware)."""
BOOT_LOCK = 1
"""What the emulated boot firmware answers for LOCK (id 8). The real value is undocumented; 1 is chosen
because a host that took it for MODE would read "idle"/"duty", the dangerous misreading."""

CountSource = Callable[[], int]
"""This puck's raw (unzeroed) motor encoder counts, from the plant's true joint positions."""

WRIST_GROUPS: frozenset[int] = frozenset((ids.GROUP_ALL_ACTUATORS, ids.GROUP_TORQUE_UPPER, ids.GROUP_WAM))
"""Groups of wrist pucks 5-7 (GRPA 0, GRPB 2, GRPC 4; btutil's defaults)."""


class MotorPuck(BusNode):
    """One motor puck: ``counts`` are its raw motor counts, ``joint_counts`` its joint encoder's."""

    def __init__(
        self,
        node: int,
        emit: Emit,
        counts: CountSource,
        boot_offset: int = 0,
        *,
        vers: int = MOTOR_VERS,
        pidx: int | None = None,
        ipnm: int = int(units.DEFAULT_IPNM),
        mt: int | None = None,
        joint_counts: CountSource | None = None,
    ) -> None:
        wrist = node > len(ids.MOTOR_NODES)
        super().__init__(node, WRIST_GROUPS if wrist else ids.MOTOR_GROUPS, emit)
        self.counts = counts
        self.joint_counts = joint_counts
        self.offset = boot_offset
        self.main_vers = vers
        """The VERS the main firmware reports (the property ids are those of VERS 175 whatever it says:
        the same from 65 up for every id the host uses)."""
        self.powered = True
        self.wake_at: float | None = None
        self.torque = 0
        """Applied torque, puck units (after MODE gating and MT clamp)."""
        self.commanded = 0
        """Last commanded torque of our slot, puck units (before gating and clamp)."""
        role = ROLE_TATER | ROLE_MAG_ENCODER | (ROLE_JOINT_ENCODER if joint_counts is not None else 0)
        self.props = {
            int(MotorProp.ROLE): role,
            int(MotorProp.SN): 1000 + node,
            int(MotorProp.ID): node,
            int(MotorProp.GRPA): ids.GROUP_ALL_ACTUATORS,
            int(MotorProp.GRPB): ids.GROUP_TORQUE_UPPER if wrist else ids.GROUP_TORQUE_LOWER,
            int(MotorProp.GRPC): ids.GROUP_WAM,
            int(MotorProp.MT): mt if mt is not None else units.DEFAULT_MT[min(node, 4) - 1],
            int(MotorProp.CTS): units.DEFAULT_CTS,
            int(MotorProp.PIDX): pidx if pidx is not None else (node - 4 if wrist else node),
            int(MotorProp.JIDX): node,
            int(MotorProp.IPNM): ipnm,
            int(MotorProp.TSTOP): 0,
        }
        self.boot_props: dict[int, int] = {
            int(BootProp.VALUE): 0,
            int(BootProp.LOCK): BOOT_LOCK,
            int(BootProp.SAVE): 0,
            int(BootProp.LOAD): 0,
        }
        """Boot-firmware-only properties (ids 7-10), answered while STAT is 0."""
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

    @property
    def torque_group(self) -> int:
        """The group whose packed torques this puck takes (GRPB)."""
        return self.props[int(MotorProp.GRPB)]

    def tick(self, now: float) -> None:
        """Finish waking once the silence is over."""
        if self.wake_at is not None and now >= self.wake_at:
            self.wake_at = None
            self.props[int(MotorProp.STAT)] = STAT_READY
            self.props[int(MotorProp.VERS)] = self.main_vers

    def table(self) -> PropertyTable:
        return BOOT_TABLE if self.stat == STAT_RESET else MOTOR_TABLE

    # --- position --------------------------------------------------------------------------------------

    def position(self) -> int:
        """Current P (counts, 32-bit inside the puck)."""
        return self.counts() + self.offset

    def read_property(self, prop: int) -> int:
        if self.stat == STAT_RESET and prop in self.boot_props:
            return self.boot_props[prop]
        if prop == MotorProp.P:
            return self.position()
        return self.props.get(prop, 0)

    def position_reply(self, counts: int | None = None) -> bytes | None:
        """The payload answering GET P: 3 bytes, or 6 with the joint encoder's counts appended; None: this
        puck does not answer. ``counts``: the raw motor counts already read for this instant (None: read
        them)."""
        p = self.position() if counts is None else counts + self.offset
        data = codec.encode_position(codec.wrap_position(p))
        if self.joint_counts is not None:
            data += codec.encode_position(codec.wrap_position(self.joint_counts()))
        return data

    # --- frames ----------------------------------------------------------------------------------------

    def handle(self, parsed: ids.ParsedId, data: bytes, now: float) -> None:
        if not self.powered:
            return
        self.tick(now)
        if self.wake_at is not None:
            return  # switching firmware: off the bus
        if parsed.group and parsed.to == self.torque_group and len(data) == codec.TORQUE_DLC:
            self._handle_torques(data)
            return
        frame = codec.decode_property(data)
        if frame.is_set:
            assert frame.value is not None
            self.note_set_length(data)
            self._handle_set(frame.prop, frame.value, now)
        elif frame.prop == MotorProp.P and self.stat == STAT_READY:
            reply = self.position_reply()
            if reply is not None:
                self.emit(ids.position_reply_id(self.node), reply)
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
            if not BOOT_TABLE.known(prop):
                raise UnknownPropertyError(f"boot firmware has no property {prop}")
            if prop == BootProp.STAT and value == STAT_READY:
                self.wake_at = now + WAKE_SILENCE_S
            else:  # a host that took this for the main firmware (SET 8 here is LOCK, not MODE)
                self.errors.count("boot_firmware_set", f"SET {BootProp(prop).name} = {value} ignored")
            return
        if not MOTOR_TABLE.known(prop):
            raise UnknownPropertyError(f"motor table has no property {prop}")
        if MOTOR_TABLE.width(prop) == 16 and not codec.INT16_MIN <= value <= codec.INT16_MAX:
            raise ValueRangeError(f"32-bit value {value} for 16-bit property {prop}")
        if prop == MotorProp.P:
            self.offset = value - self.counts()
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
