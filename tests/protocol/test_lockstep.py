"""Start-up and cycles against the emulated pucks in one process over a ``virtual`` bus (lock-step)."""

from __future__ import annotations

import math
import re

import pytest
from lockstep_support import LockStep, make_lockstep

from sim_backend.pucks.fake_plant import HOME
from wamrt.protocol import codec, ids, units
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.codec import FieldState
from wamrt.protocol.host_driver import EventKind, HostConfig, LinkState, StartupError
from wamrt.protocol.properties import STAT_READY, MotorMode, MotorProp, SafetyMode, SafetyProp


def _host_frames(frames: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
    return [f for f in frames if ids.parse_id(f[0]).from_node == ids.HOST]


def _index(frames: list[tuple[int, bytes]], arb_id: int, data: bytes) -> int:
    return frames.index((arb_id, data))


def test_startup_sequence_order(lockstep: LockStep) -> None:
    """The order of the start-up's steps (frame for frame: test_startup_trace.py)."""
    info = lockstep.host.startup()
    assert info.nodes == (1, 2, 3, 4, 10)
    assert info.woken == (1, 2, 3, 4)
    assert info.zeroed
    assert info.cts == (4096,) * 4 and info.ipnm == (2700.0,) * 4
    assert info.safety_mode == SafetyMode.IDLE
    assert info.firmware == {1: 175, 2: 175, 3: 175, 4: 175, 10: 61}
    frames = lockstep.frames()
    host = _host_frames(frames)
    get_stat = codec.encode_get(int(MotorProp.STAT))
    # 1. enumeration: GET STAT to 1..31 in order, first; only arm pucks answered it
    enum = [a for a, d in host if d == get_stat and a < 32]
    assert list(dict.fromkeys(enum)) == list(range(1, 32))  # (responders are asked STAT again)
    i_last_enum = host.index((31, get_stat))
    repliers = {
        ids.parse_id(a).from_node for a, _ in frames[: frames.index((31, get_stat))] if a & ids.GROUP_FLAG
    }
    assert repliers == {1, 2, 3, 4, 10}
    wake = codec.encode_set(int(MotorProp.STAT), STAT_READY)
    i_load = [_index(host, 10, codec.encode_set(int(SafetyProp.LOAD), p)) for p in (45, 46, 47, 48)]
    i_mode = _index(host, ids.ID_HOST_TO_SAFETY, codec.encode_get(int(SafetyProp.MODE)))
    i_wake = [_index(host, n, wake) for n in ids.MOTOR_NODES]
    i_cts = [_index(host, n, codec.encode_get(int(MotorProp.CTS))) for n in ids.MOTOR_NODES]
    i_ipnm = [_index(host, n, codec.encode_get(int(MotorProp.IPNM))) for n in ids.MOTOR_NODES]
    i_idle = _index(host, ids.ID_GET_P_GROUP4, codec.encode_set(int(MotorProp.MODE), 0))
    set_ifault = (ids.ID_HOST_TO_SAFETY, codec.encode_set(int(SafetyProp.IFAULT), 5))
    i_ifault = [i for i, f in enumerate(host) if f == set_ifault]
    home = units.joint_to_counts(HOME)
    i_setp = [_index(host, n, codec.encode_set(int(MotorProp.P), home[n - 1])) for n in ids.MOTOR_NODES]
    i_zero = _index(host, ids.ID_HOST_TO_SAFETY, codec.encode_set(int(SafetyProp.ZERO), 1))
    i_getp = _index(host, ids.ID_GET_P_GROUP4, codec.GET_P_PAYLOAD)
    assert i_last_enum < min(i_load) and i_load == sorted(i_load) and max(i_load) < i_mode < i_wake[0]
    assert i_wake == sorted(i_wake) and i_wake[-1] < min(i_cts)
    assert max(i_cts + i_ipnm) < i_idle < i_ifault[0] < min(i_setp)
    assert max(i_setp) < i_zero < i_ifault[1] < i_getp and len(i_ifault) == 2
    # only the LOADs are followed by a GET STAT handshake (libbarrett's blocking SETs)
    for i in i_load:
        assert host[i + 1] == (ids.SAFETY, get_stat)
    for i in [*i_ifault, *i_setp, i_zero]:
        assert host[i + 1][1] != get_stat
    # the safety puck's STAT was read before any other of its properties (in the boot firmware id 8 is LOCK)
    first_to_safety = [d for a, d in host if a == ids.SAFETY]
    assert first_to_safety[0] == get_stat and first_to_safety[1:4] == [b"\x01", b"\x00", get_stat]
    # every SET the host sends is DLC 6 (libbarrett's Puck::setProperty), 16-bit properties too
    sets = [(a, d) for a, d in host if d and d[0] & 0x80 and a != ids.ID_TORQUES]
    assert len(sets) >= 10 and all(len(d) == 6 for _, d in sets)
    # P replies are DLC 6 (32-bit), CTS too; IPNM DLC 4
    assert all(len(d) == 6 for a, d in frames if a in ids.PROPERTY_REPLY_IDS and d[0] == 0x80 | 68)
    assert all(len(d) == 4 for a, d in frames if a in ids.PROPERTY_REPLY_IDS and d[0] == 0x80 | 86)
    # after zeroing the host reads the plant's joint angles (to encoder resolution)
    r = lockstep.host.cycle()
    assert r.link is LinkState.OK
    for j in range(4):
        assert abs(r.q[j] - lockstep.plant.q[j]) < 2e-4
    assert lockstep.host.errors == {} and lockstep.arm.error_counts() == {}


def test_second_startup_skips_zeroing(lockstep: LockStep) -> None:
    lockstep.host.startup()
    info = lockstep.host.startup()
    assert not info.zeroed and info.woken == ()


def _activate(ls: LockStep) -> None:
    ls.host.startup()
    ls.run(3)
    ls.arm.press("activate")
    r = ls.host.wait_until_active(timeout_s=2.0)
    assert r is not None and r.safety_mode == SafetyMode.ACTIVE
    assert all(m.mode == MotorMode.TORQUE for m in ls.arm.motors)


def test_six_frames_per_cycle_and_torque_applied() -> None:
    ls = make_lockstep(config=HostConfig(safety_poll_cycles=0))
    ls.host.startup()
    ls.arm.safety.props[int(SafetyProp.VL2)] = 0  # never a velocity fault: the fake plant speeds up
    ls.arm.press("activate")
    ls.frames()
    n = 50
    readings = ls.run(n, tau=(10.0, 5.0))
    frames = ls.frames()
    assert len(frames) == 6 * n
    for k in range(n):
        cyc = frames[6 * k : 6 * k + 6]
        assert cyc[0] == (ids.ID_GET_P_GROUP4, b"\x30")
        assert sorted(a for a, _ in cyc[1:5]) == list(ids.POSITION_REPLY_IDS)
        assert all(len(d) == 3 for _, d in cyc[1:5])
        assert cyc[5] == (ids.ID_TORQUES, bytes.fromhex("AA00001DDF88BD12"))
    assert all(r.link is LinkState.OK and r.replies == 4 and r.fresh == 0xF for r in readings)
    # torques reach the plant as joint torques (puck quantisation: within 0.1 N m)
    tau = ls.plant.tau
    assert abs(tau[1] - 10.0) < 0.1 and abs(tau[3] - 5.0) < 0.1
    assert abs(tau[0]) < 0.1 and abs(tau[2]) < 0.1
    # and the arm moves: host readings follow the true joints
    assert readings[-1].q[3] > HOME[3] + 0.01
    # the reading is one cycle (2 ms) old
    assert abs(readings[-1].q[3] - ls.plant.q[3]) < 0.002 * abs(ls.plant.qd[3]) * 1.1 + 2e-4
    ls.sniffer.shutdown()


def test_safety_poll_adds_two_frames_per_period() -> None:
    ls = make_lockstep(config=HostConfig(safety_poll_cycles=10))
    ls.host.startup()
    ls.frames()
    ls.run(40)
    frames = ls.frames()
    # 6 per cycle + GET MODE / MODE reply and, the cycle after, GET PEN / PEN reply every 10 cycles. With
    # nothing spinning between the cycles (lock-step), a cycle's requests go out at the next read.
    start = ls.host.stats["cycles"] - 40
    polls = sum(1 for c in range(start, start + 40) if c % 10 in (0, 1) and c > 1)
    assert polls == 6
    assert len(frames) == 6 * 40 + 2 * polls


def test_spin_poll_sends_the_scheduled_safety_requests_between_cycles() -> None:
    ls = make_lockstep(config=HostConfig(safety_poll_cycles=10))
    ls.host.startup()
    while ls.host.stats["cycles"] % 10 != 9:
        ls.run(1)
    ls.frames()
    ls.run(1)  # cycle 10k: schedules GET MODE, sends nothing extra
    assert len(ls.frames()) == 6
    polls = ls.host.stats["safety_polls"]
    ls.host.spin_poll()
    frames = ls.frames()  # the request, and the safety puck's answer (lock-step: at once)
    assert len(frames) == 2 and frames[0] == (ids.ID_HOST_TO_SAFETY, codec.encode_get(int(SafetyProp.MODE)))
    assert ls.host.stats["safety_polls"] == polls + 1
    ls.host.spin_poll()  # sent once
    ls.run(1)  # and not again by the next read
    assert len(ls.frames()) == 6 and ls.host.stats["safety_polls"] == polls + 1


def test_torques_ignored_when_idle(lockstep: LockStep) -> None:
    lockstep.host.startup()
    lockstep.run(20, tau=(10.0, 5.0))
    assert lockstep.plant.tau == (0.0, 0.0, 0.0, 0.0)
    assert all(m.torque == 0 for m in lockstep.arm.motors)


def test_torque_clamped_to_mt(lockstep: LockStep) -> None:
    _activate(lockstep)
    lockstep.arm.safety.props[int(SafetyProp.TL2)] = 9000  # never fault: test the clamp
    lockstep.run(2, tau=(0.0, 40.0))  # J4 40 N m -> -6000 puck units > MT 4320
    assert lockstep.arm.motors[3].commanded == -6000
    assert lockstep.arm.motors[3].torque == -4320


def _fault_seen(readings: list, field: str) -> int | None:
    for k, r in enumerate(readings):
        if any(e.kind is EventKind.SAFETY_FAULT and e.value == field for e in r.events):
            return k
    return None


def test_torque_fault(lockstep: LockStep) -> None:
    _activate(lockstep)
    readings = lockstep.run(25, tau=(0.0, 40.0))  # -6000 puck units on puck 4 > TL2 5204
    assert lockstep.arm.safety.mode == SafetyMode.IDLE
    k = _fault_seen(readings, "torque")
    assert k is not None and k < 25
    r = readings[-1]
    assert r.safety_mode == SafetyMode.IDLE
    assert r.pen is not None and r.pen.torque == FieldState.FAULT and r.pen.velocity != FieldState.FAULT
    assert all(m.mode == MotorMode.IDLE for m in lockstep.arm.motors)


def test_velocity_fault_then_estop() -> None:
    ls = make_lockstep()
    _activate(ls)
    ls.host.set_property(ids.SAFETY, int(SafetyProp.IFAULT), 0)
    readings = []
    for _ in range(200):
        readings.append(ls.host.cycle((0.0, 5.0)))
        ls.clock.sleep(0.002)
        if ls.arm.safety.mode != SafetyMode.ACTIVE:
            break
    assert ls.arm.safety.faults[0] == "velocity"
    readings += ls.run(25)
    k = _fault_seen(readings, "velocity")
    assert k is not None
    assert readings[-1].pen is not None and readings[-1].pen.velocity == FieldState.FAULT
    # the fake plant coasts (damping, no brake) below VL2 within 0.5 s: no E-stop
    ls.clock.sleep(0.6)
    assert ls.arm.safety.mode == SafetyMode.IDLE


def test_velocity_fault_escalates_to_estop() -> None:
    ls = make_lockstep()
    _activate(ls)
    ls.host.set_property(ids.SAFETY, int(SafetyProp.IFAULT), 0)
    ls.plant.damping = (0.0, 0.0)
    ls.plant.qd[3] = 10.0  # tool ~3.5 m/s and nothing slows it down
    ls.run(5)
    assert ls.arm.safety.mode == SafetyMode.IDLE
    ls.run(200)  # 0.4 s
    assert ls.arm.safety.mode == SafetyMode.IDLE
    readings = ls.run(100)  # past 0.5 s: E-stop, pucks silent
    assert ls.arm.safety.mode == SafetyMode.ESTOP
    assert readings[-1].estop and readings[-1].link is LinkState.SILENT
    assert "velocity-estop" in ls.arm.safety.faults


def test_a_safety_fault_is_logged_with_the_speeds_and_the_torques(caplog: pytest.LogCaptureFixture) -> None:
    """What tells a fast arm from a silent host when the safety puck idles it: the speeds against VL2 and
    the torques applied, in the emulator's log."""
    ls = make_lockstep()
    _activate(ls)
    ls.host.set_property(ids.SAFETY, int(SafetyProp.IFAULT), 0)
    with caplog.at_level("INFO", logger="sim_backend.pucks.emulated_arm"):
        ls.run(4, tau=(0.0, 2.0))
        assert not any("safety puck fault" in r.getMessage() for r in caplog.records)
        ls.plant.damping = (0.0, 0.0)
        ls.plant.qd[3] = 10.0
        ls.run(3, tau=(0.0, 2.0))
    (line,) = [r.getMessage() for r in caplog.records if "safety puck fault" in r.getMessage()]
    tool = float(re.search(r"tool ([0-9.]+) m/s", line).group(1))  # type: ignore[union-attr]
    assert line.startswith("safety puck fault: velocity:") and tool > 3.0, line
    # the torques up to the fault (the fault itself idles the motors)
    assert "(VL2 1.00 m/s)" in line and "J4 +2.00 N m" in line, line


def test_ifault_is_a_window_of_five_samples_that_expires() -> None:
    """IFAULT masks velocity faults for that many velocity samples (sets of position replies), then
    expires: libbarrett sets it to its velocity-fault history length, 5, before the first cycle."""
    ls = make_lockstep()
    ls.host.startup()
    safety = ls.arm.safety
    assert safety.ifault == 4  # 5, minus the sample of the start-up's own position read
    ls.arm.press("activate")
    ls.plant.damping = (0.0, 0.0)
    ls.plant.qd[3] = 10.0  # tool ~3.5 m/s, inside the window: masked
    ls.run(2)
    assert safety.mode == SafetyMode.ACTIVE and safety.ifault == 2
    ls.run(2)  # the window closes while the excursion goes on: it faults at the next check
    assert safety.ifault == 0
    ls.run(1)
    assert safety.mode == SafetyMode.IDLE and safety.faults == ["velocity"]


def test_ifault_window_has_closed_long_before_activation(lockstep: LockStep) -> None:
    """The window is counted in samples, idle or not: the loop's first cycles close it."""
    lockstep.host.startup()
    lockstep.run(10)
    assert lockstep.arm.safety.ifault == 0
    lockstep.arm.press("activate")
    lockstep.plant.qd[3] = 10.0
    lockstep.run(2)
    assert lockstep.arm.safety.mode == SafetyMode.IDLE and lockstep.arm.safety.faults == ["velocity"]


def test_heartbeat_fault() -> None:
    ls = make_lockstep()
    _activate(ls)
    ls.run(10)
    ls.clock.sleep(0.03)  # host paused 30 ms: still fine
    assert ls.arm.safety.mode == SafetyMode.ACTIVE
    ls.run(5)
    ls.clock.sleep(0.06)  # 60 ms without position traffic
    assert ls.arm.safety.mode == SafetyMode.IDLE
    readings = ls.run(25)
    k = _fault_seen(readings, "heartbeat")
    assert k is not None and k < 25
    assert readings[-1].safety_mode == SafetyMode.IDLE
    assert readings[-1].pen is not None and readings[-1].pen.heartbeat == FieldState.FAULT


def test_estop_detected_as_silent_pucks() -> None:
    ls = make_lockstep()
    _activate(ls)
    ls.run(5)
    ls.arm.press("estop")
    readings = ls.run(25)
    assert readings[0].link is LinkState.SILENT
    k = next(i for i, r in enumerate(readings) if r.estop)
    assert k < 25
    assert any(e.kind is EventKind.ESTOP for r in readings for e in r.events)
    # recovery: release, start-up again (pucks rebooted in the monitor firmware)
    ls.arm.press("release")
    info = ls.host.startup()
    assert info.woken == (1, 2, 3, 4) and not info.zeroed
    assert ls.run(1)[0].link is LinkState.OK


def test_replies_lost_after_twenty_silent_cycles() -> None:
    ls = make_lockstep()
    ls.host.startup()
    ls.run(3)
    ls.arm.drop_probability = 1.0  # emulator deaf: no replies, safety silent too
    readings = ls.run(30)
    lost = [r for r in readings if any(e.kind is EventKind.REPLIES_LOST for e in r.events)]
    assert len(lost) == 1 and lost[0].silent_cycles == 20
    assert not lost[0].estop  # not known to be an E-stop: the safety puck did not answer
    ls.arm.drop_probability = 0.0
    r = ls.run(1)[0]
    assert r.link is LinkState.OK and any(e.kind is EventKind.REPLIES_RESTORED for e in r.events)


def test_random_drops_survived_and_counted() -> None:
    ls = make_lockstep(drop_probability=0.01, seed=7, config=HostConfig(reply_timeout_s=0.0005))
    ls.host.startup()
    ls.arm.safety.props[int(SafetyProp.VL2)] = 0  # never a velocity fault: the fake plant speeds up
    ls.arm.press("activate")
    n = 500
    readings = ls.run(n, tau=(0.5, 0.2))
    missing = ls.host.stats["missing_replies"]
    assert missing == sum(4 - r.replies for r in readings)
    assert ls.arm.dropped > 0
    # a dropped GET P costs 4 replies; a dropped torque frame or safety poll costs none
    assert 0 < missing <= 4 * ls.arm.dropped
    ok = sum(r.link is LinkState.OK for r in readings)
    assert ok > 0.9 * n
    assert all(math.isfinite(q) for r in readings for q in r.q)
    assert ls.arm.safety.mode == SafetyMode.ACTIVE  # one lost cycle is no heartbeat fault


def test_malformed_frames_never_crash(lockstep: LockStep) -> None:
    ls = lockstep
    ls.host.startup()
    inject = open_inject(ls)
    bad_to_pucks = [
        (0x001, b""),  # wrong DLC
        (0x001, b"\x30\x00"),  # wrong DLC
        (0x001, b"\x7f"),  # unknown property
        (0x001, b"\xb1\x00\x01\x00"),  # SET of the upper half of P
        (0x00A, b"\x85\x01\x00\x00"),  # bad byte 1
        (ids.ID_TORQUES, b"\xab" + bytes(7)),  # bad torque header
        (0x404, b"\x30\x00\x00"),  # wrong DLC GET
    ]
    bad_to_host = [
        (0x423, b"\x80\x00"),  # position reply wrong DLC
        (0x426, b"\x80\x00\x01"),  # property reply wrong DLC
        (0x426, b"\xb1\x00\x00\x00"),  # unknown property
        (0x4E3, b"\x80\x00\x00"),  # from unknown node 7
        (0x0E0, b"\x00"),  # node 7 to host, directed
        (0x403, b"\x30"),  # from the host id
    ]
    for arb, data in bad_to_pucks + bad_to_host:
        inject.send(arb, data)
    ls.run(5)
    arm_errors = ls.arm.error_counts()
    assert arm_errors.get("wrong_dlc", 0) >= 2
    assert arm_errors.get("unknown_property", 0) >= 2
    assert arm_errors.get("bad_header", 0) >= 2
    host_errors = ls.host.errors
    assert host_errors.get("wrong_dlc", 0) >= 2
    assert host_errors.get("unknown_property", 0) >= 1
    assert host_errors.get("unknown_node", 0) >= 2
    assert host_errors.get("from_host", 0) >= 1
    assert ls.run(1)[0].link is LinkState.OK


def open_inject(ls: LockStep) -> FramePort:
    bus = open_bus("virtual", ls.sniffer.channel_info.split()[-1])
    ls.buses.append(bus)
    return FramePort(bus)


def test_startup_fails_when_a_ready_puck_does_not_answer_get_p(lockstep: LockStep) -> None:
    """STAT says ready but GET P goes unanswered: start-up fails (the caller retries) instead of
    succeeding into an arm that faults at once."""
    puck = lockstep.arm.motors[1]
    reply = puck.position_reply
    puck.position_reply = lambda counts=None: None  # type: ignore[method-assign]
    with pytest.raises(StartupError, match=r"pucks \[2\] do not answer GET P"):
        lockstep.host.startup()
    puck.position_reply = reply  # type: ignore[method-assign]
    lockstep.host.startup()
    assert lockstep.host.cycle().link is LinkState.OK
