"""The puck protocol over real SocketCAN ``vcan0``, in a QEMU guest (this host kernel has no SocketCAN).

One VM boot per module runs ``guest_protocol_check.py`` (python-can smoke check, then the emulated pucks
in a second process against :class:`~wamrt.protocol.host_driver.HostDriver`) and prints one JSON line that
the tests below judge. The guest's clock counts its instructions (``vm.ICOUNT``), so every time below is
guest time, independent of what else the host runs; in it a GET P -> 4 replies round trip of the Python
host and emulator takes ~0.7 ms, and the torque cycles run at :data:`RATE_HZ` with the emulator's time
dilated (:data:`TIME_SCALE`) so that a host stall, which the guest still sees while it idles, stays well
inside the safety puck's heartbeat window.

Skipped, with the reason, when QEMU, a readable kernel image, busybox-static or the vcan/9p modules are
missing (``make sysdeps`` installs them).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

import pytest
from vm import VmResult, default_cache_dir, resolve_module_order, run_in_vm, vm_available

PROJECT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(PROJECT / "tests" / "protocol"))  # libbarrett's sequence, shared with those tests
from libbarrett_startup import differences, host_frames, startup_part, timing_shortfalls  # noqa: E402

GUEST_SCRIPT = Path(__file__).resolve().with_name("guest_protocol_check.py")
RESULT_PREFIX = "WAMRT-RESULT "
RATE_HZ = 50.0
"""Torque cycle rate in the guest, Hz."""
DURATION_S = 2.0
TIME_SCALE = 0.1
"""Emulator seconds per guest second: 50 Hz in the guest = 500 Hz for the pucks' timers (50 ms heartbeat =
25 cycles, as on the real arm), and the heartbeat window is 0.5 s of guest time: the guest's clock still
follows the host's while it idles, so a stall of the whole host (this VM pauses both CPUs for up to ~0.1 s
every 120 s) must not look like a silent host."""
EMULATOR_PERIOD_S = 0.005
"""Emulator plant/safety tick period in the guest, s."""
SMOKE_FRAMES = 200
VM_TIMEOUT_S = 300.0
"""Wall-clock limit of the one VM run (boot 16 s on a quiet host, 31 s with both CPUs busy; the whole run
58-98 s wall)."""
MIN_OK_FRACTION = 0.9
"""Cycles with all four position replies before the deadline (18 ms; the round trip is ~0.7 ms of guest
time). Measured with the counted clock: 100 % of the cycles, quiet or with two busy processes on the
host. Without it (the guest's clock on the host's wall clock), 38 of 1000 cycles were incomplete on a quiet
host and the safety puck faulted on the heartbeat with one busy process beside it."""
MAX_SILENT_FRACTION = 0.05
"""Cycles with no reply before the deadline."""
MAX_RTT_P50_US = 5000.0
"""GET P -> fourth reply, median, guest us (0.67 ms measured with the counted clock, 8.9-14 ms without)."""

_AVAILABLE, _WHY = vm_available()
needs_vm = pytest.mark.skipif(not _AVAILABLE, reason=f"vcan VM unavailable: {_WHY}")
"""Skip with the reason :func:`vm_available` gives (no QEMU, no readable kernel, no vcan module...)."""


def _python() -> str:
    venv = PROJECT / ".venv" / "bin" / "python"
    if not venv.exists():
        pytest.skip(f"no project venv python at {venv}")
    return str(venv)


def _tail(text: str, n: int = 60) -> str:
    return "\n".join(text.splitlines()[-n:])


@pytest.fixture(scope="module")
def guest() -> dict[str, Any]:
    """Boot the VM once, run the guest checks, return their parsed JSON (plus ``vm`` figures)."""
    cmd = [_python(), str(GUEST_SCRIPT), "--rate", str(RATE_HZ), "--duration", str(DURATION_S)]
    cmd += ["--smoke-frames", str(SMOKE_FRAMES), "--emulator-period", str(EMULATOR_PERIOD_S)]
    cmd += ["--time-scale", str(TIME_SCALE)]
    res: VmResult = run_in_vm(cmd, VM_TIMEOUT_S, str(PROJECT))
    lines = [ln for ln in res.output.splitlines() if ln.startswith(RESULT_PREFIX)]
    if res.timed_out or not lines:
        pytest.fail(
            f"guest run failed (rc {res.returncode}, timed out {res.timed_out}, wall {res.wall_s:.1f} s)\n"
            f"--- console tail ---\n{_tail(res.console)}"
        )
    result: dict[str, Any] = json.loads(lines[-1][len(RESULT_PREFIX) :])
    result["vm"] = {"returncode": res.returncode, "boot_s": res.boot_s, "wall_s": res.wall_s}
    result["guest_log"] = "\n".join(ln for ln in res.output.splitlines() if ln.startswith("guest:"))
    (default_cache_dir() / "last_result.json").write_text(json.dumps(result, indent=2))
    print(f"\nvcan VM: boot {res.boot_s:.1f} s, wall {res.wall_s:.1f} s\n{result['guest_log']}")
    return result


def _part(result: dict[str, Any], name: str) -> dict[str, Any]:
    part = result.get(name)
    assert part is not None, f"no {name!r} in the guest result"
    assert "error" not in part, f"{name} check raised in the guest: {part['error']}\n{part.get('traceback')}"
    return dict(part)


@pytest.mark.vcan
@needs_vm
def test_guest_ran_in_vm_with_vcan(guest: dict[str, Any]) -> None:
    """The checks ran inside the guest (not on the host) and exited cleanly."""
    assert guest["in_vm"] is True
    assert guest["vm"]["returncode"] == 0
    assert math.isfinite(guest["vm"]["boot_s"])
    assert guest["smoke"]["sysfs_vcan0"] is True


@pytest.mark.vcan
@needs_vm
def test_socketcan_smoke(guest: dict[str, Any], record_property: Any) -> None:
    """python-can ``socketcan`` on vcan0: every ping arrives intact and is answered; kernel filters work."""
    smoke = _part(guest, "smoke")
    record_property("smoke_rtt_p50_us", smoke["rtt"]["p50_us"])
    assert smoke["bus_class"] == "SocketcanBus"
    assert smoke["frames_received"] == smoke["frames_sent"] == SMOKE_FRAMES
    assert smoke["pongs"] == SMOKE_FRAMES
    assert smoke["mismatches"] == 0
    assert smoke["rtt"]["n"] == SMOKE_FRAMES and smoke["rtt"]["p50_us"] > 0
    assert smoke["filter_ok"], f"kernel filter let through {smoke['filter_received']}"


@pytest.mark.vcan
@needs_vm
def test_protocol_startup_and_torque_cycles_over_vcan(guest: dict[str, Any], record_property: Any) -> None:
    """Emulated pucks and host driver in two processes on vcan0: start-up, 6 frames per cycle, then
    ``DURATION_S`` of torque cycles with zero protocol errors and the arm still active."""
    p = _part(guest, "protocol")
    cyc = p["cycles"]
    for k in ("startup_s", "emulator_start_s"):
        record_property(k, p[k])
    record_property("rtt_p50_us", cyc["rtt"]["p50_us"])
    record_property("rtt_p99_us", cyc["rtt"]["p99_us"])
    assert p["bus_class"] == "SocketcanBus"
    # start-up completed
    st = p["startup"]
    assert st["nodes"] == [1, 2, 3, 4, 10]
    assert st["woken"] == [1, 2, 3, 4] and st["zeroed"] is True
    assert st["cts"] == [4096] * 4 and all(v > 0 for v in st["ipnm"])
    assert p["activated"] is True
    # exactly 6 frames per cycle on both sides
    w = p["window"]
    assert w["emu_in"] == 2 * w["cycles"] and w["emu_out"] == 4 * w["cycles"]
    assert w["host_sent"] == 2 * (w["cycles"] + 1)  # + the checking cycle
    # nothing lost or duplicated on the bus since start-up began
    assert w["host_received_total"] == w["emu_out_total"] + w["last_cycle_replies"]
    assert w["host_sent_total"] == w["emu_in_total"] + 2
    # torque cycles
    n = round(RATE_HZ * DURATION_S)
    assert cyc["n"] == n
    # a few cycles may see their replies late (checked below to be late, not lost), but not many
    assert cyc["links"]["ok"] >= MIN_OK_FRACTION * n, f"incomplete cycles: {cyc['links']}"
    # guest time counts instructions: a round trip is ~0.7 ms of it; on the host's wall clock it was ~10 ms
    assert cyc["rtt"]["p50_us"] < MAX_RTT_P50_US, f"round trip {cyc['rtt']}: is the guest clock counted?"
    assert cyc["links"]["silent"] <= MAX_SILENT_FRACTION * n, f"silent cycles: {cyc['links']}"
    # a reply that missed its deadline and lands in the next cycle's window makes that cycle's own reply
    # look duplicated (position replies carry no sequence number): bounded by the misses
    assert cyc["duplicate_replies"] <= cyc["missing_replies"]
    assert cyc["achieved_hz"] > 0.5 * RATE_HZ
    assert cyc["q2_advance"] > 1e-3, "J2 torque did not move the plant forward"
    assert not [e for e in cyc["events"] if e.startswith(("safety_fault", "estop", "replies_lost"))]
    # zero protocol errors on both sides, arm still active, emulator exited cleanly
    assert p["host_errors"] == {}
    assert p["emulator"]["errors"] == {}
    assert p["emulator"]["faults"] == []
    assert p["emulator_active_at_end"] is True
    assert p["emulator"]["dropped"] == 0
    # replies that missed their deadline were late, not lost: every frame sent arrived exactly once
    f = p["final"]
    assert f["host_received_total"] == f["emu_out_total"] + f["last_cycle_replies"]
    assert f["host_sent_total"] == f["emu_in_total"] + 2
    assert p["emulator_exit"] == 0


def _trace(frames: list[list[Any]]) -> list[tuple[int, str, float]]:
    return startup_part(host_frames([(int(a), bytes.fromhex(d), float(t)) for a, d, t, _ in frames]))


@pytest.mark.vcan
@needs_vm
def test_startup_over_real_socketcan_is_libbarretts(guest: dict[str, Any]) -> None:
    """The host's start-up on vcan0, as its bus log and as ``candump -L`` (an independent sniffer) saw it,
    is libbarrett's frame for frame, and leaves the pucks at least libbarrett's waits."""
    p = _part(guest, "protocol")
    trace = p["trace"]
    logged = _trace([f for f in trace["bus_log"] if not f[3]])  # what the host sent
    assert differences(logged) == []
    assert timing_shortfalls(logged, slack_s=1e-4) == []
    assert p["bus_log_dropped"] == 0
    if trace["candump"] is None:
        pytest.skip("can-utils not installed: no independent sniffer in the guest (make sysdeps)")
    sniffed = _trace(trace["candump"])
    assert differences(sniffed) == []
    assert timing_shortfalls(sniffed, slack_s=1e-4) == []  # kernel timestamps
    # every frame on the bus during the start-up, the pucks' answers too, is in the host's log, in order
    on_bus = [(a, d) for a, d, _, _ in trace["candump"]]
    in_log = [(a, d) for a, d, _, _ in trace["bus_log"]]
    assert in_log[: len(on_bus)] == on_bus


@pytest.mark.vcan
@needs_vm
def test_canplayer_replays_the_bus_log(guest: dict[str, Any]) -> None:
    """can-utils' ``canplayer`` reads the log python-can wrote: replayed onto vcan0, ``candump`` sees the
    logged frames again."""
    r = _part(guest, "replay")
    if "skipped" in r:
        pytest.skip(r["skipped"])
    assert r["canplayer_rc"] == 0, r["canplayer_stderr"]
    assert len(r["logged"]) > 100 and r["replayed"] == r["logged"]


@pytest.mark.vcan
@needs_vm
def test_vm_reports_guest_exit_code_and_output() -> None:
    """The harness returns the guest command's own exit code and output (a second, short boot)."""
    res = run_in_vm(["sh", "-c", "echo hello-from-guest; ls /sys/class/net; exit 7"], 150.0, str(PROJECT))
    assert not res.timed_out, _tail(res.console)
    assert res.returncode == 7, _tail(res.console)
    assert "hello-from-guest" in res.output
    assert "vcan0" in res.output.split()


def test_module_order_puts_dependencies_first(tmp_path: Path) -> None:
    """``modules.dep`` resolution: dependencies before dependents, built-ins skipped, missing reported."""
    d = tmp_path / "mods"
    d.mkdir()
    (d / "modules.dep").write_text(
        "kernel/net/can/can-raw.ko.xz: kernel/net/can/can.ko.xz\n"
        "kernel/net/can/can.ko.xz:\n"
        "kernel/drivers/net/can/vcan.ko.zst: kernel/drivers/net/can/dev/can-dev.ko.zst\n"
        "kernel/drivers/net/can/dev/can-dev.ko.zst:\n"
    )
    (d / "modules.builtin").write_text("kernel/drivers/virtio/virtio_pci.ko\n")
    order = resolve_module_order(d, ("virtio_pci", "can_raw", "vcan", "can"))
    assert order == [
        "kernel/net/can/can.ko.xz",
        "kernel/net/can/can-raw.ko.xz",
        "kernel/drivers/net/can/dev/can-dev.ko.zst",
        "kernel/drivers/net/can/vcan.ko.zst",
    ]
    with pytest.raises(RuntimeError, match="9p"):
        resolve_module_order(d, ("9p",))
