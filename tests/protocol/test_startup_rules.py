"""What the host's start-up does and refuses, as libbarrett does (lock-step against the emulated arm and
its variants): safety limits reloaded, IFAULT before every first cycle, a 7-DOF arm refused, 6-byte
positions read, the firmware gate, the safety puck's STAT read before its MODE."""

from __future__ import annotations

import pytest
from lockstep_support import LockStep, make_lockstep

from sim_backend.pucks.emulated_arm import ArmVariant
from wamrt.protocol import codec, ids
from wamrt.protocol.errors import StartupError
from wamrt.protocol.host_driver import EventKind, LinkState
from wamrt.protocol.properties import SafetyMode, SafetyProp


def _host_sets(ls: LockStep) -> list[tuple[int, bytes]]:
    return [
        (a, d)
        for a, d in ls.frames()
        if ids.parse_id(a).from_node == ids.HOST and d and d[0] & codec.SET_BIT and a != ids.ID_TORQUES
    ]


def test_safety_limits_an_earlier_program_left_are_reloaded(lockstep: LockStep) -> None:
    """libbarrett's SafetyModule constructor: VL1, VL2, TL1, TL2 from EEPROM (DEF, then LOAD)."""
    props = lockstep.arm.safety.props
    for prop, value in (
        (SafetyProp.VL1, 0),
        (SafetyProp.VL2, 0),
        (SafetyProp.TL1, 9000),
        (SafetyProp.TL2, 9000),
    ):
        props[int(prop)] = value
    lockstep.host.startup()
    assert [props[int(p)] for p in (45, 46, 47, 48)] == [2048, 4096, 4731, 5204]


def test_ifault_is_set_before_the_first_cycle_of_every_start_up(lockstep: LockStep) -> None:
    ls = lockstep
    ls.host.startup()
    ls.run(10)
    assert ls.arm.safety.ifault == 0  # the window has expired
    ls.frames()
    info = ls.host.startup()  # zeroed already: no zeroing, IFAULT all the same
    assert not info.zeroed
    reload = [(ids.SAFETY, codec.encode_set(cmd, p)) for p in (45, 46, 47, 48) for cmd in (32, 31)]
    assert _host_sets(ls) == [
        *reload,  # SET DEF = id, SET LOAD = id
        (ids.ID_GET_P_GROUP4, codec.encode_set(8, 0)),  # MODE idle
        (ids.SAFETY, codec.encode_set(55, 5)),  # IFAULT = 5
    ]
    assert ls.arm.safety.ifault == 4  # 5, minus the start-up's own position read


def test_a_seven_dof_arm_is_refused_by_name_and_nothing_is_set() -> None:
    ls = make_lockstep(variant=ArmVariant(dof=7))
    with pytest.raises(StartupError, match=r"a 7-DOF WAM answers \(found \[1, 2, 3, 4, 5, 6, 7, 10\]\)"):
        ls.host.startup()
    assert _host_sets(ls) == []
    assert ls.host.found == {1: 0, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0, 7: 0, 10: 2}
    assert "unknown_node" not in ls.host.errors  # taken, not dropped as unknown nodes
    assert ls.arm.error_counts() == {}


def test_joint_encoder_pucks_six_byte_positions_are_read() -> None:
    ls = make_lockstep(variant=ArmVariant(joint_encoders=True))
    ls.host.startup()
    readings = ls.run(5)
    assert all(r.link is LinkState.OK for r in readings)
    for j in range(4):
        assert abs(readings[-1].q[j] - ls.plant.q[j]) < 2e-4
    assert ls.host.errors == {} and ls.arm.error_counts() == {}


def test_motor_firmware_from_vers_65_is_driven() -> None:
    """libbarrett's property lists give every id used here the same number from VERS 65 to 175."""
    ls = make_lockstep(variant=ArmVariant(motor_vers=65))
    info = ls.host.startup()
    assert info.firmware[1] == 65
    assert ls.run(1)[0].link is LinkState.OK


def test_motor_firmware_before_vers_65_is_refused_by_name() -> None:
    ls = make_lockstep(variant=ArmVariant(motor_vers=64))
    with pytest.raises(StartupError, match=r"puck 1 firmware VERS 64 is older than 65"):
        ls.host.startup()


def test_safety_firmware_before_vers_61_is_refused_by_name_and_nothing_is_set() -> None:
    ls = make_lockstep(variant=ArmVariant(safety_vers=60))
    with pytest.raises(
        StartupError, match=r"safety puck firmware VERS 60 is older than 61: .*ZERO 55, PEN 85"
    ):
        ls.host.startup()
    assert _host_sets(ls) == []


def test_safety_puck_in_boot_firmware_is_refused_before_its_mode_is_read() -> None:
    """In the boot firmware id 8 is LOCK: the host reads STAT first and never asks for "MODE"."""
    ls = make_lockstep(variant=ArmVariant(safety_boot_firmware=True))
    with pytest.raises(StartupError, match=r"safety puck is in its boot firmware \(STAT 0\)"):
        ls.host.startup()
    to_safety = [d for a, d in ls.frames() if a == ids.SAFETY]
    assert to_safety == [b"\x05", b"\x01", b"\x00", b"\x05"]  # STAT, ROLE, VERS, STAT: no MODE, no SET
    # a LOCK answer is never taken for MODE: counted, not stored
    assert ls.host.try_get(ids.SAFETY, int(SafetyProp.MODE), 0.01) is None
    assert ls.host.errors == {"boot_firmware_reply": 1}
    assert ls.host.safety_mode is None


def test_host_estop(lockstep: LockStep) -> None:
    """SET MODE 0 on the safety puck (libbarrett SafetyModule::setMode): the pucks lose power."""
    ls = lockstep
    ls.host.startup()
    ls.arm.press("activate")
    assert ls.host.wait_until_active(1.0) is not None
    ls.host.request_estop()
    readings = ls.run(25)
    assert ls.arm.safety.mode == SafetyMode.ESTOP
    assert readings[-1].estop and readings[-1].link is LinkState.SILENT
    assert any(e.kind is EventKind.ESTOP for r in readings for e in r.events)
