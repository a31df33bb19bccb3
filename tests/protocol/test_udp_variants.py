"""Arm variants end to end, host and emulated pucks in two processes over ``udp_multicast``: a 7-DOF arm is
refused by name before anything is SET; pucks with joint encoders (6-byte positions) are driven; bad
frames from another node are counted once per kind and never stop the cycles."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from wamrt.bench.bus import FakeArmProcess
from wamrt.protocol import codec, ids
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.bus_log import BusLog, read_frames
from wamrt.protocol.errors import StartupError
from wamrt.protocol.host_driver import HostConfig, HostDriver, LinkState

pytest.importorskip("msgpack")

# Generous deadlines: a slow shared 2-core machine must not fail these (timing belongs to the bench).
CFG = dict(reply_timeout_s=0.05, property_timeout_s=0.2, enumerate_wait_s=0.005)


def _host(arm: FakeArmProcess) -> HostDriver:
    return HostDriver(FramePort(open_bus("udp_multicast", port=arm.port)), HostConfig(**CFG))  # type: ignore[arg-type]


def test_a_seven_dof_arm_is_refused_before_anything_is_set(tmp_path: Path) -> None:
    with FakeArmProcess("udp_multicast", extra_args=("--dof", "7")) as arm:
        host = _host(arm)
        log = BusLog(tmp_path / "host.log")
        host.port.bus_log = log
        try:
            with pytest.raises(
                StartupError, match=r"a 7-DOF WAM answers \(found \[1, 2, 3, 4, 5, 6, 7, 10\]\)"
            ):
                host.startup()
        finally:
            log.close()
            host.port.close()
        emu = arm.stats()
    sent = [bytes(m.data) for m in read_frames(tmp_path / "host.log") if not m.is_rx]
    assert sent and not any(d[0] & codec.SET_BIT for d in sent)  # GETs only: nothing was changed
    assert host.errors == {} and emu["errors"] == {}


def test_joint_encoder_pucks_are_driven_end_to_end() -> None:
    with FakeArmProcess("udp_multicast", extra_args=("--joint-encoders",)) as arm:
        host = _host(arm)
        try:
            info = host.startup()
            assert info.nodes == (1, 2, 3, 4, 10) and all(host.roles[n] & 0x4000 for n in ids.MOTOR_NODES)
            arm.press("activate")
            assert host.wait_until_active(3.0) is not None
            readings = []
            for _ in range(100):
                readings.append(host.cycle((0.5, 0.1)))
                time.sleep(0.002)
            assert sum(r.link is LinkState.OK for r in readings) >= 95
            assert readings[-1].q[1] > readings[0].q[1]  # the J2 torque moves the plant
            assert host.errors == {}
        finally:
            host.port.close()
        emu = arm.stats()
    assert emu["errors"] == {} and emu["safety_mode"] == 2


def test_bad_frames_from_another_node_are_counted_once_per_kind_and_cycles_go_on() -> None:
    with FakeArmProcess("udp_multicast") as arm:
        host = _host(arm)
        intruder = FramePort(open_bus("udp_multicast", port=arm.port))
        try:
            host.startup()
            bad = [
                (0x423, bytes(5)),  # position reply, DLC 5
                (0x4E3, codec.encode_position(7)),  # a wrist puck's position (no such puck here)
                (0x4E6, codec.encode_reply(5, 2, wide=False)),  # a reply from node 7, never enumerated
                (0x546, bytes.fromhex("8800")),  # a reply of DLC 2
            ]
            for _ in range(3):
                for arb, data in bad:
                    intruder.send(arb, data)
                readings = [host.cycle() for _ in range(5)]
                assert readings[-1].link is LinkState.OK
            assert host.errors == {"wrong_dlc": 6, "unknown_node": 6}
        finally:
            intruder.close()
            host.port.close()
