"""Host driver and emulated pucks in two processes over ``udp_multicast`` (private port per test)."""

from __future__ import annotations

import time
from collections.abc import Iterator

import pytest

from wamrt.bench.bus import FakeArmProcess
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.codec import FieldState
from wamrt.protocol.host_driver import EventKind, HostConfig, HostDriver, JointReading, LinkState
from wamrt.protocol.properties import SafetyMode

pytest.importorskip("msgpack")

# Generous deadlines: a slow shared 2-core machine must not fail these (timing belongs to the bench).
CFG = dict(reply_timeout_s=0.05, property_timeout_s=0.2)


@pytest.fixture
def arm() -> Iterator[FakeArmProcess]:
    with FakeArmProcess("udp_multicast") as a:
        yield a


def _host(arm: FakeArmProcess, **kw: object) -> HostDriver:
    cfg = HostConfig(**{**CFG, **kw})  # type: ignore[arg-type]
    return HostDriver(FramePort(open_bus("udp_multicast", port=arm.port)), cfg)


def _run(host: HostDriver, n: int, tau: tuple[float, float] = (0.0, 0.0)) -> list[JointReading]:
    out = []
    for _ in range(n):
        out.append(host.cycle(tau))
        time.sleep(0.002)
    return out


def test_startup_cycles_and_torque_fault(arm: FakeArmProcess) -> None:
    host = _host(arm, safety_poll_cycles=0)
    t0 = time.monotonic()
    info = host.startup()
    assert time.monotonic() - t0 < 3.0
    assert info.nodes == (1, 2, 3, 4, 10) and info.zeroed
    arm.press("activate")
    host.cfg.safety_poll_cycles = 20
    assert host.wait_until_active(3.0) is not None
    # exactly 6 frames per cycle on the bus (no safety polls in this window)
    host.cfg.safety_poll_cycles = 0
    _run(host, 5)  # let the last safety poll's reply arrive
    emu0 = arm.stats()
    s0, r0 = host.stats["frames_sent"], host.stats["frames_received"]
    n = 100
    readings = _run(host, n, (0.5, 0.1))
    assert host.stats["frames_sent"] - s0 == 2 * n
    assert host.stats["frames_received"] - r0 == 4 * n
    emu1 = arm.stats()
    assert emu1["frames_in"] - emu0["frames_in"] == 2 * n
    assert emu1["frames_out"] - emu0["frames_out"] == 4 * n
    assert all(r.link is LinkState.OK for r in readings)
    assert readings[-1].q[1] > readings[0].q[1]  # J2 torque moves the fake plant
    # torque fault across processes: idle with the torque PEN bit, reported within 25 cycles
    host.cfg.safety_poll_cycles = 20
    readings = _run(host, 25, (0.0, 40.0))
    assert any(e.kind is EventKind.SAFETY_FAULT and e.value == "torque" for r in readings for e in r.events)
    last = readings[-1]
    assert last.safety_mode == SafetyMode.IDLE
    assert last.pen is not None and last.pen.torque == FieldState.FAULT
    assert host.errors == {} and arm.stats()["errors"] == {}
    host.port.close()


def test_the_safety_poll_and_its_reply_are_handled_between_cycles(arm: FakeArmProcess) -> None:
    """On the udp fast path the loop's spin (``spin_poll``) sends the poll a read scheduled and dispatches
    the reply as it arrives: the next cycle exchanges only its own six frames."""
    host = _host(arm, safety_poll_cycles=4)
    host.startup()
    arm.press("activate")
    assert host.wait_until_active(3.0) is not None
    while host.stats["cycles"] % 4 != 3:
        _run(host, 1)
    _run(host, 1)  # schedules GET MODE
    polls, sent, received = (host.stats[k] for k in ("safety_polls", "frames_sent", "frames_received"))
    end = time.monotonic() + 0.5
    while host.stats["frames_received"] == received and time.monotonic() < end:
        host.spin_poll()
    assert host.stats["safety_polls"] == polls + 1 and host.stats["frames_sent"] == sent + 1
    assert host.stats["frames_received"] == received + 1  # the MODE reply, dispatched in the spin
    assert host.safety_mode == SafetyMode.ACTIVE
    host.cycle()
    assert host.stats["frames_received"] == received + 5 and host.stats["frames_sent"] == sent + 3
    assert host.errors == {}
    host.port.close()


def test_estop_detected_within_25_cycles(arm: FakeArmProcess) -> None:
    host = _host(arm)
    host.startup()
    arm.press("activate")
    assert host.wait_until_active(3.0) is not None
    _run(host, 10)
    arm.press("estop")
    readings = _run(host, 40)
    first_silent = next(i for i, r in enumerate(readings) if r.link is LinkState.SILENT)
    detected = next(i for i, r in enumerate(readings) if r.estop)
    assert detected - first_silent <= 25
    assert readings[-1].silent_cycles >= 20
    host.port.close()


def test_drops_and_malformed_frames_across_processes(arm: FakeArmProcess) -> None:
    host = _host(arm, reply_timeout_s=0.01)
    host.startup()
    arm.press("activate")
    assert host.wait_until_active(3.0) is not None
    arm.command("drop 0.01")
    n = 400
    readings = _run(host, n)
    assert sum(r.link is LinkState.OK for r in readings) > 0.9 * n
    emu = arm.stats()
    assert emu["dropped"] > 0
    assert host.stats["missing_replies"] > 0
    assert emu["safety_mode"] == SafetyMode.ACTIVE
    arm.command("drop 0")
    # malformed frames to the emulator: counted, never crash
    for arb, data in [
        (0x001, b""),
        (0x001, b"\x7f"),
        (0x401, b"\xab" + bytes(7)),
        (0x00A, b"\x85\x01\x00\x00"),
    ]:
        host.port.send(arb, data)
        time.sleep(0.002)
    r = _run(host, 5)[-1]
    assert r.link is LinkState.OK
    errors = arm.stats()["errors"]
    assert errors.get("wrong_dlc", 0) >= 1 and errors.get("unknown_property", 0) >= 1
    assert errors.get("bad_header", 0) >= 2
    host.port.close()
