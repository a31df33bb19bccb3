"""The host's start-up, traced with the bus log, against libbarrett's written down from its source
(``libbarrett_startup.py``): ids, DLCs, values and order frame for frame, and the waits libbarrett leaves
the pucks. Once in lock-step (emulator time: exact), once through the daemon (``make_daemon`` with a bus
log, what ``wamrt daemon --bus-log`` runs) against the emulator in another process over udp_multicast.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from libbarrett_startup import (
    ARM,
    LIBBARRETT_STARTUP,
    MINIMUM_DURATION_S,
    differences,
    host_frames,
    late_enumeration_answers,
    startup_part,
    timing_shortfalls,
)
from lockstep_support import LockStep

from wamrt.bench.bus import FakeArmProcess
from wamrt.config import load_config
from wamrt.protocol import ids
from wamrt.protocol.bus_log import BusLog, read_frames
from wamrt.rt.service import make_daemon, open_bus_log
from wamrt.settings import replace


def _trace(path: Path, rx: bool | None = False) -> list[tuple[int, bytes, float]]:
    """Frames of a bus log (``rx``: only received ones, False: only sent ones, None: all)."""
    return [
        (m.arbitration_id, bytes(m.data), float(m.timestamp))
        for m in read_frames(path)
        if rx is None or m.is_rx == rx
    ]


def test_lockstep_startup_is_libbarretts_frame_for_frame(lockstep: LockStep, tmp_path: Path) -> None:
    path = tmp_path / "host.log"
    log = BusLog(path, "virtual", clock=lockstep.plant.time)  # emulator time: the waits are exact
    lockstep.host.port.bus_log = log
    lockstep.host.startup()
    log.close()
    got = startup_part(host_frames(_trace(path)))
    assert differences(got) == []
    assert timing_shortfalls(got, slack_s=1e-9) == []
    duration = got[-1][2] - got[0][2]
    assert 1.0 < duration <= MINIMUM_DURATION_S, duration  # no slower than libbarrett's sleeps alone
    # every GET to an arm puck was answered by it, to group 6, before the host's next frame
    frames = _trace(path, rx=None)
    for i, (arb, data, _) in enumerate(frames):
        if arb in ARM and len(data) == 1:
            reply_id, reply = frames[i + 1][:2]
            assert reply_id == ids.property_reply_id(arb) and reply[0] == 0x80 | data[0], (i, frames[i + 1])
    assert lockstep.host.errors == {} and lockstep.arm.error_counts() == {}


def _wait(cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()


def _live_startup(tmp_path: Path) -> tuple[Path, Path, BusLog, dict[str, int]]:
    """One daemon start-up against the emulator in another process; the two bus logs' paths, the daemon's
    log and the emulator's error counts."""
    tmp_path.mkdir(exist_ok=True)
    host_path, emu_path = tmp_path / "daemon.log", tmp_path / "emulator.log"
    with FakeArmProcess("udp_multicast", extra_args=("--bus-log", str(emu_path))) as emu:
        cfg = load_config(None)
        cfg = replace(
            cfg,
            # 5 ms per enumeration id, not libbarrett's 1 ms: the emulator is a Python process on a shared
            # 2-core machine and may answer late (then in another order); the wait stays >= libbarrett's.
            bus=replace(
                cfg.bus, interface="udp_multicast", port=emu.port, enumerate_wait_ms=ENUMERATE_WAIT_MS
            ),
            loop=replace(
                cfg.loop, rate_hz=250.0, cpu=-1, priority=0, reply_timeout_us=2000.0, hold_cycles=100
            ),
            daemon=replace(cfg.daemon, controller="gravity", reference="hold"),
        )
        log = open_bus_log(cfg, str(host_path))
        daemon = make_daemon(cfg, bus_port=emu.port, bus_log=log)
        daemon.start()
        try:
            assert _wait(lambda: daemon.mode == "idle", 15.0), daemon.mode
            time.sleep(0.1)  # a few cycles
        finally:
            daemon.stop()
            log.close()
        emu_errors = emu.stats()["errors"]
    return host_path, emu_path, log, emu_errors


ENUMERATE_WAIT_MS = 5.0


def test_daemon_bus_log_of_a_real_time_startup_is_libbarretts(tmp_path: Path) -> None:
    # A machine stall longer than the enumeration's wait makes a puck's answer late, and the host then meets
    # it in another order (libbarrett would miss the puck): the trace shows that, and only then is the
    # start-up tried again, at most twice.
    for attempt in range(3):
        host_path, emu_path, log, emu_errors = _live_startup(tmp_path / str(attempt))
        got = startup_part(host_frames(_trace(host_path)))
        late = late_enumeration_answers(_trace(host_path, rx=None), ENUMERATE_WAIT_MS * 1e-3)
        if not (differences(got) and late):
            break
    assert log.dropped == 0 and log.written > 200
    assert differences(got) == [], f"answers later than the wait from nodes {late}"
    assert timing_shortfalls(got, slack_s=1e-4) == []
    assert got[-1][2] - got[0][2] < 3.0  # libbarrett's sleeps alone take 1.27 s; a loaded machine adds
    # the emulator's own trace received the same frames, in the same order
    heard = [(a, d) for a, d, _ in host_frames(_trace(emu_path, rx=True))]
    assert heard[: len(LIBBARRETT_STARTUP)] == LIBBARRETT_STARTUP
    assert emu_errors == {}
