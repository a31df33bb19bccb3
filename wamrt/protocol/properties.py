"""Property ids of the WAM pucks, as the emulator advertises them.

Motor pucks run firmware VERS >= 175 and the safety puck VERS >= 61 (libbarrett tables ``PL_Motor[20]`` and
``PL_Safety[8]``, see `shared/research/wam-puck-protocol-sources.md` section 3.3). A puck in the boot
firmware (STAT = 0) answers only :data:`BOOT_PROPS`. 32-bit properties occupy two consecutive ids; the
second one is a placeholder and is not a property. Replies carry DLC 4 for 16-bit and DLC 6 for 32-bit ones.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

MOTOR_VERS = 175
"""Main-firmware version the emulated motor pucks advertise."""
SAFETY_VERS = 61
"""Main-firmware version the emulated safety puck advertises."""
MONITOR_VERS = 2
"""Version the boot firmware (monitor) reports before the puck is woken."""

ROLE_TATER = 0
"""ROLE & 0x1F of a motor puck."""
ROLE_SAFETY = 2
"""ROLE & 0x1F of the safety puck."""
ROLE_MAG_ENCODER = 0x100
"""ROLE option bit: magnetic encoder on serial."""

STAT_RESET = 0
"""STAT: boot (monitor) firmware."""
STAT_READY = 2
"""STAT: main firmware running."""


class MotorMode(IntEnum):
    """Motor puck MODE values."""

    IDLE = 0
    DUTY = 1
    TORQUE = 2
    PID = 3
    VELOCITY = 4
    TRAPEZOIDAL = 5


class SafetyMode(IntEnum):
    """Safety puck MODE values."""

    ESTOP = 0
    IDLE = 1
    ACTIVE = 2


class Common(IntEnum):
    """Ids common to every table (and the only ones the boot firmware answers)."""

    VERS = 0
    ROLE = 1
    SN = 2
    ID = 3
    ERROR = 4
    STAT = 5
    ADDR = 6


class MotorProp(IntEnum):
    """Motor puck properties used by wamrt (VERS >= 175)."""

    VERS = 0
    ROLE = 1
    SN = 2
    ID = 3
    ERROR = 4
    STAT = 5
    ADDR = 6
    MODE = 8
    GRPA = 26
    GRPB = 27
    GRPC = 28
    T = 42
    MT = 43
    P = 48
    CTS = 68
    PIDX = 70
    TSTOP = 78
    JIDX = 85
    IPNM = 86


class SafetyProp(IntEnum):
    """Safety puck properties used by wamrt (VERS >= 61)."""

    VERS = 0
    ROLE = 1
    SN = 2
    ID = 3
    ERROR = 4
    STAT = 5
    ADDR = 6
    MODE = 8
    GRPA = 26
    GRPB = 27
    GRPC = 28
    ZERO = 42
    PEN = 43
    SAFE = 44
    VL1 = 45
    VL2 = 46
    TL1 = 47
    TL2 = 48
    VOLTL1 = 49
    VOLTL2 = 50
    VOLTH1 = 51
    VOLTH2 = 52
    PWR = 53
    MAXPWR = 54
    IFAULT = 55
    VNOM = 56


@dataclass(frozen=True)
class PropertyTable:
    """A firmware's property table: the valid ids and which of them are 32-bit."""

    name: str
    ids: frozenset[int]
    wide: frozenset[int]
    """32-bit properties (reply DLC 6); all others are 16-bit (reply DLC 4)."""

    def known(self, prop: int) -> bool:
        """True if ``prop`` is a property of this table."""
        return prop in self.ids

    def width(self, prop: int) -> int:
        """Bit width (16 or 32) of a known property."""
        return 32 if prop in self.wide else 16


# Motor VERS >= 175: ids 0..108, minus the upper halves of the 32-bit properties.
_MOTOR_WIDE = frozenset((48, 50, 52, 54, 56, 58, 66, 68, 74, 88, 94, 96, 98))
"""P, DP, E, OT, CT, M, MECH, CTS, IOFF, HALLH, EN, JP, JOFST."""
MOTOR_TABLE = PropertyTable(
    "motor>=175",
    frozenset(range(109)) - frozenset(p + 1 for p in _MOTOR_WIDE),
    _MOTOR_WIDE,
)

_SAFETY_WIDE = frozenset((int(SafetyProp.PEN),))
SAFETY_TABLE = PropertyTable("safety>=61", frozenset(range(57)), _SAFETY_WIDE)

BOOT_PROPS = frozenset(int(p) for p in Common)
"""Properties a puck in the boot firmware (STAT = 0) answers: VERS, ROLE, SN, ID, ERROR, STAT, ADDR."""
BOOT_TABLE = PropertyTable("monitor", BOOT_PROPS, frozenset())

# Defaults of the emulated arm (and libbarrett/btutil).
DEFAULT_VL1 = 2048
"""Velocity warning, Q4.12 m/s (0.5 m/s)."""
DEFAULT_VL2 = 4096
"""Velocity fault, Q4.12 m/s (1.0 m/s); 0 = never fault."""
DEFAULT_TL1 = 4731
"""Torque warning, puck units."""
DEFAULT_TL2 = 5204
"""Torque fault, puck units."""
VELOCITY_SCALE = 4096.0
"""VL1/VL2 units per m/s (Q4.12)."""
