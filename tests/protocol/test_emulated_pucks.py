"""The emulated pucks answer as the real firmware does, driven by raw frames (no host driver): the boot
firmware's property list, short SETs, the safety puck's EEPROM commands and MODE rules, and the arm
variants (7-DOF, joint encoders, firmware versions, a safety puck in its boot firmware)."""

from __future__ import annotations

import pytest
from lockstep_support import LockStep, make_lockstep

from sim_backend.encoders import joint_encoder_counts
from sim_backend.pucks.emulated_arm import ArmVariant
from wamrt.protocol import codec, ids
from wamrt.protocol.properties import (
    ROLE_JOINT_ENCODER,
    STAT_READY,
    STAT_RESET,
    BootProp,
    MotorMode,
    MotorProp,
    SafetyMode,
    SafetyProp,
)


def _get(ls: LockStep, node: int, prop: int) -> list[tuple[int, bytes]]:
    """The answers (frames after the request) to one GET."""
    return ls.inject(node, codec.encode_get(prop))[1:]


def _value(ls: LockStep, node: int, prop: int) -> int:
    replies = _get(ls, node, prop)
    assert len(replies) == 1 and replies[0][0] == ids.property_reply_id(node), replies
    got, value = codec.decode_reply(replies[0][1])
    assert got == prop
    return value


def _set(ls: LockStep, node: int, prop: int, value: int) -> None:
    assert ls.inject(node, codec.encode_set(prop, value))[1:] == []  # a SET is never answered


def _wake(ls: LockStep, node: int) -> None:
    _set(ls, node, int(MotorProp.STAT), STAT_READY)
    ls.clock.sleep(0.02)


def test_boot_firmware_answers_its_own_property_list(lockstep: LockStep) -> None:
    """libbarrett's PL_Monitor: VALUE 7, LOCK 8, SAVE 9, LOAD 10 besides VERS..ADDR; id 8 is LOCK."""
    ls = lockstep
    assert ls.arm.motors[0].stat == STAT_RESET
    for prop in (BootProp.VALUE, BootProp.LOCK, BootProp.SAVE, BootProp.LOAD):
        replies = _get(ls, 1, int(prop))
        assert len(replies) == 1 and len(replies[0][1]) == 4  # 16-bit
    assert _value(ls, 1, int(BootProp.LOCK)) == 1
    assert ls.arm.error_counts() == {}
    assert _get(ls, 1, 11) == []  # not in the list: no answer, counted
    assert ls.arm.error_counts() == {"unknown_property": 1}


def test_boot_firmware_ignores_and_counts_sets_other_than_the_wake_up(lockstep: LockStep) -> None:
    ls = lockstep
    _set(ls, 1, int(BootProp.LOCK), 0)  # a host that took id 8 for MODE
    assert ls.arm.error_counts() == {"boot_firmware_set": 1}
    assert _value(ls, 1, int(BootProp.LOCK)) == 1 and ls.arm.motors[0].stat == STAT_RESET
    _wake(ls, 1)
    assert ls.arm.motors[0].stat == STAT_READY
    assert _value(ls, 1, int(MotorProp.MODE)) == int(MotorMode.IDLE)  # id 8 is MODE in the main firmware


def test_a_dlc_4_set_is_taken_and_counted(lockstep: LockStep) -> None:
    """No Barrett host sends one; the firmware's acceptance is undocumented: taken, made visible."""
    ls = lockstep
    ls.inject(ids.SAFETY, codec.encode_reply(int(SafetyProp.VL2), 1234, wide=False))
    assert ls.arm.safety.props[int(SafetyProp.VL2)] == 1234
    assert ls.arm.error_counts() == {"short_set": 1}
    _set(ls, ids.SAFETY, int(SafetyProp.VL2), 4096)
    assert ls.arm.error_counts() == {"short_set": 1}


def test_safety_def_load_and_save(lockstep: LockStep) -> None:
    """SET DEF = id: firmware default; SET LOAD = id: from EEPROM; SET SAVE = id: to EEPROM."""
    ls = lockstep
    vl2 = int(SafetyProp.VL2)
    _set(ls, ids.SAFETY, vl2, 0)  # an earlier program's "never fault"
    _set(ls, ids.SAFETY, int(SafetyProp.DEF), vl2)
    assert _value(ls, ids.SAFETY, vl2) == 4096
    _set(ls, ids.SAFETY, vl2, 3000)
    _set(ls, ids.SAFETY, int(SafetyProp.SAVE), vl2)
    _set(ls, ids.SAFETY, vl2, 0)
    _set(ls, ids.SAFETY, int(SafetyProp.LOAD), vl2)
    assert _value(ls, ids.SAFETY, vl2) == 3000
    _set(ls, ids.SAFETY, int(SafetyProp.DEF), vl2)  # DEF is the firmware's default, not the EEPROM's
    assert _value(ls, ids.SAFETY, vl2) == 4096
    _set(ls, ids.SAFETY, int(SafetyProp.LOAD), -1)  # all of them
    assert _value(ls, ids.SAFETY, vl2) == 3000
    assert ls.arm.error_counts() == {}
    _set(ls, ids.SAFETY, int(SafetyProp.LOAD), 120)  # no such property: counted, nothing changes
    assert ls.arm.error_counts() == {"unknown_property": 1}
    assert _value(ls, ids.SAFETY, vl2) == 3000


def test_host_may_estop_and_idle_but_never_raise_the_mode(lockstep: LockStep) -> None:
    """libbarrett SafetyModule::setMode: the module ignores E-stop -> idle and idle -> active."""
    ls = lockstep
    safety = ls.arm.safety
    mode = int(SafetyProp.MODE)
    for n in ids.MOTOR_NODES:
        _wake(ls, n)
    _set(ls, ids.SAFETY, mode, int(SafetyMode.ACTIVE))  # idle -> active: ignored
    assert safety.mode == SafetyMode.IDLE and safety.refused_mode_sets == 1
    ls.arm.press("activate")
    assert all(m.mode == MotorMode.TORQUE for m in ls.arm.motors)
    _set(ls, ids.SAFETY, mode, int(SafetyMode.IDLE))  # active -> idle: done
    assert safety.mode == SafetyMode.IDLE
    assert all(m.mode == MotorMode.IDLE for m in ls.arm.motors)
    _set(ls, ids.SAFETY, mode, int(SafetyMode.ESTOP))  # E-stop: done, motor pucks unpowered
    assert safety.mode == SafetyMode.ESTOP and "host-estop" in safety.faults
    assert _get(ls, 1, int(MotorProp.STAT)) == []
    assert _value(ls, ids.SAFETY, mode) == int(SafetyMode.ESTOP)  # the safety puck still answers
    _set(ls, ids.SAFETY, mode, int(SafetyMode.IDLE))  # E-stop -> idle: ignored
    assert safety.mode == SafetyMode.ESTOP and safety.refused_mode_sets == 2
    ls.arm.press("release")  # the operator's Shift-Idle
    assert safety.mode == SafetyMode.IDLE
    assert _value(ls, 1, int(MotorProp.STAT)) == STAT_RESET  # the pucks rebooted
    assert ls.arm.error_counts() == {}


def test_seven_dof_variant_has_wrist_pucks_that_answer() -> None:
    ls = make_lockstep(variant=ArmVariant(dof=7))
    answers = {}
    for n in range(1, 11):
        replies = _get(ls, n, int(MotorProp.STAT))
        if replies:
            answers[n] = codec.decode_reply(replies[0][1])[1]
    assert answers == {1: 0, 2: 0, 3: 0, 4: 0, 5: 0, 6: 0, 7: 0, 10: STAT_READY}
    for n in range(1, 8):
        _wake(ls, n)
    replies = ls.inject(ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD)[1:]
    assert sorted(a for a, _ in replies) == [ids.position_reply_id(n) for n in range(1, 8)]
    wrist = ls.arm.wrist
    assert [p.torque_group for p in wrist] == [ids.GROUP_TORQUE_UPPER] * 3
    assert [_value(ls, p.node, int(MotorProp.PIDX)) for p in wrist] == [1, 2, 3]
    ls.arm.press("activate")
    ls.inject(ids.make_id(True, ids.HOST, ids.GROUP_TORQUE_UPPER), codec.encode_torques(10, 20, 30, 0))
    assert [p.torque for p in wrist] == [10, 20, 30]
    assert [m.torque for m in ls.arm.motors] == [0, 0, 0, 0]  # group 2 is not theirs
    assert ls.arm.error_counts() == {}


def test_joint_encoder_variant_sends_six_byte_positions() -> None:
    ls = make_lockstep(variant=ArmVariant(joint_encoders=True))
    for n in ids.MOTOR_NODES:
        _wake(ls, n)
        assert _value(ls, n, int(MotorProp.ROLE)) & ROLE_JOINT_ENCODER
    replies = dict(ls.inject(ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD)[1:])
    je = joint_encoder_counts(ls.plant.joint_positions())
    for n in ids.MOTOR_NODES:
        data = replies[ids.position_reply_id(n)]
        assert len(data) == 6
        assert codec.decode_position(data) == codec.wrap_position(ls.arm.motors[n - 1].position())
        assert codec.decode_position(data[3:]) == codec.wrap_position(je[n - 1])
    assert je[3] != 0  # home: J4 at 3.13 rad


def test_firmware_version_variants() -> None:
    ls = make_lockstep(variant=ArmVariant(motor_vers=65, safety_vers=60))
    assert _value(ls, ids.SAFETY, int(SafetyProp.VERS)) == 60
    _wake(ls, 1)
    assert _value(ls, 1, int(MotorProp.VERS)) == 65


def test_safety_puck_in_boot_firmware_answers_lock_for_id_8() -> None:
    ls = make_lockstep(variant=ArmVariant(safety_boot_firmware=True))
    assert _value(ls, ids.SAFETY, int(SafetyProp.STAT)) == STAT_RESET
    assert _value(ls, ids.SAFETY, 8) == 1  # LOCK: a host reading "MODE" here would see "idle"
    assert _get(ls, ids.SAFETY, int(SafetyProp.PEN)) == []
    assert ls.arm.error_counts() == {"unknown_property": 1}


@pytest.mark.parametrize("kwargs", [{"dof": 5}, {"dof": 3}, {"motor_vers": -1}, {"safety_vers": 1 << 15}])
def test_bad_variants_are_refused(kwargs: dict[str, int]) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        ArmVariant(**kwargs)  # type: ignore[arg-type]
