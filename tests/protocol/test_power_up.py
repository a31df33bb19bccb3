"""Frames sent to the emulated arm before it serves (a host polling while the emulator process starts) are
discarded unanswered, as pucks that were not powered never saw them."""

from __future__ import annotations

import threading

from sim_backend.pucks.emulated_arm import EmulatedArm
from sim_backend.pucks.fake_plant import FakePlant
from wamrt.protocol import codec, ids
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.properties import MotorProp


def test_frames_queued_before_serving_are_discarded_unanswered() -> None:
    host = FramePort(open_bus("virtual", "wamrt-power-up"))
    arm_port = FramePort(open_bus("virtual", "wamrt-power-up"))
    arm = EmulatedArm(arm_port, FakePlant())
    try:
        payload = codec.GET_P_PAYLOAD
        for _ in range(50):
            assert host.send(ids.ID_GET_P_GROUP4, payload)
        stop = threading.Event()
        t = threading.Thread(target=arm.run_forever, args=(stop,), kwargs={"period_s": 0.001})
        t.start()
        stop.wait(0.05)
        stop.set()
        t.join(2.0)
        assert arm.before_power_up == 50
        assert arm.frames_out == 0  # nothing answered
        assert host.recv(0.05) is None
        # Once serving, requests are answered (a puck in reset answers GET STAT).
        stop.clear()
        t = threading.Thread(target=arm.run_forever, args=(stop,), kwargs={"period_s": 0.001})
        t.start()
        stop.wait(0.05)
        assert host.send(1, codec.encode_get(int(MotorProp.STAT)))
        got = host.recv(0.5)
        stop.set()
        t.join(2.0)
        assert got is not None
    finally:
        host.close()
        arm_port.close()
