"""Property ids of the WAM pucks, as the emulator advertises them and the host uses them.

The emulated motor pucks report firmware VERS 175 and the safety puck VERS 61 (libbarrett's
``src/products/property_list.cpp``, tables ``PL_Motor[20]`` and ``PL_Safety[8]``). The host accepts motor
firmware from :data:`MIN_MOTOR_VERS` (65): libbarrett's tables give every id used here the same number from
VERS 65 to 175 (at VERS 64 CTS is 66, PIDX 68). Safety firmware below :data:`MIN_SAFETY_VERS` (61) numbers
its properties differently (ZERO 55, PEN 85, VL2 91, IFAULT 100) and is refused. A puck in the boot firmware
(STAT = 0) answers only :data:`BOOT_PROPS` (libbarrett's ``PL_Monitor``), where id 8 is LOCK, not MODE.
32-bit properties occupy two consecutive ids; the second one is a placeholder and is not a property.
Replies carry DLC 4 for 16-bit and DLC 6 for 32-bit ones; SETs are always DLC 6.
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
MIN_MOTOR_VERS = 65
"""Oldest motor firmware the host drives: from here on libbarrett's property lists give every id the host
uses (VERS..ADDR 0-6, MODE 8, GRPA-C 26-28, T 42, MT 43, P 48, CTS 68, PIDX 70, TSTOP 78, JIDX 85, IPNM 86)
the number it has at VERS 175."""
MIN_SAFETY_VERS = 61
"""Oldest safety firmware the host drives: before it the safety table is another (ZERO 55, PEN 85,
VL1/VL2 90/91, TL1/TL2 92/93, IFAULT 100, SAVE/LOAD/DEF 87/88/89 at VERS 51-60)."""

ROLE_TATER = 0
"""ROLE & 0x1F of a motor puck."""
ROLE_SAFETY = 2
"""ROLE & 0x1F of the safety puck."""
ROLE_MAG_ENCODER = 0x100
"""ROLE option bit: magnetic encoder on serial."""
ROLE_JOINT_ENCODER = 0x4000
"""ROLE option bit: optical joint encoder on the encoder port (libbarrett ``RO_OpticalEncOnEnc``); such a
puck answers GET P with 6 bytes."""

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
    """Ids common to every table."""

    VERS = 0
    ROLE = 1
    SN = 2
    ID = 3
    ERROR = 4
    STAT = 5
    ADDR = 6


class BootProp(IntEnum):
    """The boot firmware's (monitor's) properties, libbarrett's ``PL_Monitor``: id 8 is LOCK here."""

    VERS = 0
    ROLE = 1
    SN = 2
    ID = 3
    ERROR = 4
    STAT = 5
    ADDR = 6
    VALUE = 7
    LOCK = 8
    SAVE = 9
    LOAD = 10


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
    SAVE = 30
    """SET SAVE = id: store property ``id``'s value in EEPROM."""
    LOAD = 31
    """SET LOAD = id: load property ``id`` from EEPROM."""
    DEF = 32
    """SET DEF = id: set property ``id`` to its firmware default."""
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

BOOT_PROPS = frozenset(int(p) for p in BootProp)
"""Properties a puck in the boot firmware (STAT = 0) answers: VERS, ROLE, SN, ID, ERROR, STAT, ADDR, VALUE,
LOCK, SAVE, LOAD."""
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
SAFETY_LIMITS: tuple[SafetyProp, SafetyProp, SafetyProp, SafetyProp] = (
    SafetyProp.VL1,
    SafetyProp.VL2,
    SafetyProp.TL1,
    SafetyProp.TL2,
)
"""The limits libbarrett reloads at every start (``SafetyModule::setDefaultSafetyLimits``: for each,
SET DEF = id, then SET LOAD = id and a GET STAT), so that limits an earlier program left never carry over."""
SAFETY_EEPROM_DEFAULTS: dict[int, int] = {
    int(SafetyProp.VL1): DEFAULT_VL1,
    int(SafetyProp.VL2): DEFAULT_VL2,
    int(SafetyProp.TL1): DEFAULT_TL1,
    int(SafetyProp.TL2): DEFAULT_TL2,
    int(SafetyProp.VOLTL1): 36,
    int(SafetyProp.VOLTL2): 30,
    int(SafetyProp.VOLTH1): 54,
    int(SafetyProp.VOLTH2): 57,
}
"""Firmware defaults of the emulated safety puck's storable properties (Barrett's wiki and btutil), also
its EEPROM contents until a SET SAVE."""
VELOCITY_SCALE = 4096.0
"""VL1/VL2 units per m/s (Q4.12)."""
