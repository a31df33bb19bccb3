"""Real processes: the daemon (its loop thread here) against the PyBullet emulator process over
udp_multicast. Killing the emulator mid-run faults the daemon quickly and the loop keeps running; a new
emulator on the same bus is re-initialised (reset_fault -> start-up again) and activated without restarting
the daemon.

Timing margins are generous (a slow, loaded 2-core machine); the measured figure is printed, and
``wamrt bench`` is where timing belongs.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable

import pytest

from wamrt.bench.bus import PYBULLET_EMULATOR, FakeArmProcess
from wamrt.config import TelemetrySettings, load_config
from wamrt.rt.daemon import ControlDaemon
from wamrt.rt.service import make_daemon
from wamrt.settings import replace

pytest.importorskip("pybullet")


def _wait(cond: Callable[[], bool], timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.005)
    return cond()


def _drain_events(d: ControlDaemon) -> list[dict]:
    return list(d.events.get_all(0.0))


def _activate(daemon: ControlDaemon, emu: FakeArmProcess) -> None:
    """Press activate until the daemon runs active. One retry, after a reset, is allowed for a heartbeat
    fault of the emulated safety puck: 50 ms without position traffic, which a stall of this 2-core VM can
    cause (cyclictest has measured 100 ms ones here); this test is about the link, not that fault."""
    for attempt in range(2):
        emu.press("activate")
        if _wait(lambda: daemon.mode in ("active", "fault"), 10.0) and daemon.mode == "active":
            return
        if attempt == 0 and "heartbeat" in daemon.fault:
            print(f"retrying activation after: {daemon.fault}")
            daemon.reset_fault()
            assert _wait(lambda: daemon.mode == "idle", 5.0), (daemon.mode, daemon.fault)
    raise AssertionError((daemon.mode, daemon.fault))


def test_emulator_killed_then_restarted_without_restarting_the_daemon() -> None:
    cfg = load_config(None)
    cfg = replace(
        cfg,
        loop=replace(cfg.loop, rate_hz=500.0, cpu=-1, priority=0, reply_timeout_us=1200.0, hold_cycles=40),
        # Gravity compensation holds the arm still: this test is about the link, not the controller.
        daemon=replace(cfg.daemon, controller="gravity"),
        telemetry=TelemetrySettings(rate_hz=50.0),
        bus=replace(cfg.bus, interface="udp_multicast"),
    )
    emu = FakeArmProcess("udp_multicast", module=PYBULLET_EMULATOR)
    daemon = make_daemon(cfg, bus_port=emu.port)
    emu2: FakeArmProcess | None = None
    try:
        daemon.start()
        assert _wait(lambda: daemon.mode == "idle", 20.0), daemon.mode
        _activate(daemon, emu)
        time.sleep(1.0)
        assert daemon.mode == "active", daemon.fault
        _drain_events(daemon)
        # The release times the bench reads: whole periods apart (more than one where releases were skipped).
        i1 = daemon.rings.recorded
        rel = [daemon.rings.release_ns[i & (daemon.rings.capacity - 1)] for i in range(i1 - 200, i1)]
        assert all(b > a and (b - a) % 2_000_000 == 0 for a, b in itertools.pairwise(rel)), rel

        # Kill the emulator (SIGKILL: no goodbye on the bus).
        emu.proc.kill()
        t_kill = time.monotonic()
        emu.proc.wait(5)
        assert _wait(lambda: daemon.mode == "fault", 5.0), daemon.mode
        events = _drain_events(daemon)
        faults = [e for e in events if e["kind"] == "fault"]
        assert faults, events
        latency_ms = (faults[0]["t"] - t_kill) * 1e3
        assert abs(daemon.fault_at - faults[0]["t"]) < 0.01
        print(f"fault reported {latency_ms:.1f} ms after the kill: {faults[0]['detail']}")
        # The fault comes once hold_cycles periods (40 ms at 500 Hz) have gone without replies, never
        # before; 400 ms leaves room for this VM's stalls (up to about 115 ms), not for a lost fault.
        hold_ms = daemon.cfg.loop.hold_cycles * 1e3 / daemon.cfg.loop.rate_hz
        assert hold_ms - 2.0 <= latency_ms < 400.0, latency_ms
        assert "position repl" in faults[0]["detail"]["reason"]

        # The loop keeps running in fault (zero torque, still polling the bus).
        c0 = daemon.cycles
        time.sleep(0.3)
        assert daemon.cycles > c0 + 10
        assert daemon._loop_thread is not None and daemon._loop_thread.is_alive()

        # A new emulator on the same bus; reset the fault: start-up runs again, then activate.
        emu2 = FakeArmProcess("udp_multicast", port=emu.port, module=PYBULLET_EMULATOR)
        result = daemon.reset_fault()
        assert result["mode"] == "disconnected"  # the link was lost: re-initialise
        up = _wait(lambda: daemon.mode == "idle", 20.0)
        events = _drain_events(daemon)
        link_stats = dict(getattr(daemon.driver, "stats", {}))
        port = getattr(daemon.driver, "port", None)
        port_stats = {
            k: getattr(port, k, None) for k in ("sent", "received", "echoes", "malformed", "send_errors")
        }
        host_errors = dict(getattr(daemon.driver, "errors", {}))
        assert up, (daemon.mode, daemon.fault, link_stats, port_stats, host_errors, emu2.stats())
        assert any(e["kind"] == "bus" and e["detail"].get("startup") == "ok" for e in events), events
        _activate(daemon, emu2)
        time.sleep(1.0)
        assert daemon.mode == "active", daemon.fault
        assert daemon.set_controller("position")["controller"] == "position"
    finally:
        daemon.stop()
        if daemon.driver is not None:
            daemon.driver.port.close()  # type: ignore[attr-defined]
        emu.close()
        if emu2 is not None:
            emu2.close()


def test_the_failover_bench_times_a_kill_and_the_recovery() -> None:
    from wamrt.bench.loop import run_failover_bench

    r = run_failover_bench(rate_hz=500.0, repeats=1)
    assert r["hold_cycles"] == load_config(None).loop.hold_cycles and r["hold_ms"] == 40.0
    # A stall of this machine may fault the arm before the kill (CI saw one 855 ms before it): that kill
    # times nothing, is named, and is done again.
    assert len(r["faults_before_kill"]) <= 1, r
    (latency,) = r["fault_latency_ms"]
    # The fault comes after the held cycles, never before (the bench prints the figure; 400 ms: this VM's
    # stalls). The first held cycle may have begun before the kill (the kill landing between its request
    # and the reply deadline; CI measured 37.6 ms): the earliest fault is then one period and the reply
    # deadline short of hold_cycles periods.
    cfg = load_config(None)
    earliest = r["hold_ms"] - 1e3 / r["rate_hz"] - cfg.loop.reply_timeout_us * 1e-3
    assert earliest <= latency < 400.0, r
    assert r["fault_reasons"] == ["no position replies for 20 cycles"]
    assert r["loop_ran_in_fault"] == [True]
    (rec,) = r["recovery_s"]
    # a new emulator (PyBullet and the pucks) and the daemon's start-up again: 1.1 s measured
    assert rec is not None and rec < 6.0, rec
