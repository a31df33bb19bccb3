"""Guest side of the vcan VM tests: real SocketCAN checks, run inside the QEMU guest by ``test_vcan_vm.py``.

    python tests/vcan/guest_protocol_check.py [--rate 50] [--duration 2] [--smoke-frames 200]

Two checks, each reported (never asserted here: the host-side tests judge the figures):

- ``smoke``: python-can opens ``socketcan`` on ``vcan0`` twice; the sockets exchange ping/pong frames
  (round trip measured), and a kernel filter on one socket must drop a frame it does not match;
- ``protocol``: the emulated pucks (``python -m sim_backend.pucks.fake_plant_node --bus socketcan``,
  a second process) and :class:`wamrt.protocol.host_driver.HostDriver` in this process, both on vcan0:
  start-up, activation through the emulator's pendant, a window with exactly 6 frames per cycle checked
  on both sides, then ``--duration`` s of sinusoidal torque cycles at ``--rate`` Hz (absolute deadlines).
  The start-up is traced twice: by the host's bus log (:class:`wamrt.protocol.bus_log.BusLog`) and, when
  can-utils is installed, by ``candump -L vcan0`` (an independent sniffer, the way a libbarrett start-up
  is recorded); the host-side test compares both with libbarrett's sequence;
- ``replay`` (can-utils only): ``canplayer`` replays the start of the host's bus log onto vcan0 while
  ``candump`` records it: the frames must come back as written (canplayer reads the log python-can wrote).

Prints progress lines, then exactly one line ``WAMRT-RESULT <json>``; exit code 0 if both checks ran to
the end (whatever their figures), 1 if one raised.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import select
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from typing import IO, Any

import can

PROJECT = Path(__file__).resolve().parents[2]
if str(PROJECT) not in sys.path:
    sys.path.insert(0, str(PROJECT))

from wamrt.protocol.bus import FramePort, open_bus  # noqa: E402
from wamrt.protocol.bus_log import BusLog, read_frames  # noqa: E402
from wamrt.protocol.host_driver import HostConfig, HostDriver, LinkState  # noqa: E402
from wamrt.protocol.properties import SafetyMode  # noqa: E402

RESULT_PREFIX = "WAMRT-RESULT "
CHANNEL = "vcan0"
ENUMERATE_WAIT_S = 0.05
"""The host's wait per enumeration id in the guest (libbarrett's 1 ms is too short for the emulator, a
Python process ~20x slower here than on the host; a later answer would change the frame order)."""
REPLAY_FRAMES = 120


def _frames(path: Path) -> list[list[Any]]:
    """A log's frames as [id, hex, time, rx] (JSON-friendly)."""
    return [
        [m.arbitration_id, bytes(m.data).hex().upper(), float(m.timestamp), bool(m.is_rx)]
        for m in read_frames(path)
    ]


class Candump:
    """``candump -L vcan0`` into a file, if can-utils is installed (else :attr:`path` is None)."""

    def __init__(self, path: Path) -> None:
        self.path: Path | None = None
        self.proc: subprocess.Popen[bytes] | None = None
        exe = shutil.which("candump")
        if exe is None:
            return
        self.path = path
        self._out = path.open("wb")
        self.proc = subprocess.Popen([exe, "-L", CHANNEL], stdout=self._out, stderr=subprocess.DEVNULL)
        time.sleep(0.5)  # its socket is bound before the first frame

    def stop(self) -> list[list[Any]] | None:
        if self.proc is None or self.path is None:
            return None
        time.sleep(0.2)
        self.proc.send_signal(signal.SIGINT)
        self.proc.wait(10)
        self._out.close()
        return _frames(self.path)


def _percentiles_us(values: list[float]) -> dict[str, float]:
    ok = sorted(v for v in values if not math.isnan(v))
    if not ok:
        return {"n": 0, "p50_us": math.nan, "p99_us": math.nan, "max_us": math.nan}

    def pct(p: float) -> float:
        return ok[min(len(ok) - 1, max(0, math.ceil(p / 100.0 * len(ok)) - 1))] * 1e6

    return {"n": len(ok), "p50_us": pct(50), "p99_us": pct(99), "max_us": ok[-1] * 1e6}


def _log(msg: str) -> None:
    print(f"guest: {msg}", flush=True)


# --- smoke -------------------------------------------------------------------------------------------


def smoke_check(n_frames: int) -> dict[str, Any]:
    """Two python-can socketcan buses on vcan0: ping (0x123) / pong (0x321) with payload checks, and a
    kernel filter check (a 0x555 frame must not reach a socket filtering on 0x123)."""
    out: dict[str, Any] = {"sysfs_vcan0": os.path.exists(f"/sys/class/net/{CHANNEL}")}
    a = can.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False)
    b = can.Bus(interface="socketcan", channel=CHANNEL, receive_own_messages=False)
    try:
        out["bus_class"] = type(a).__name__
        received = mismatches = pongs = 0
        rtts: list[float] = []
        for i in range(n_frames):
            payload = i.to_bytes(4, "little") + b"\xa5\x5a"
            t0 = time.perf_counter()
            a.send(can.Message(arbitration_id=0x123, data=payload, is_extended_id=False), 0.1)
            m = b.recv(1.0)
            if m is None:
                continue
            received += 1
            if m.arbitration_id != 0x123 or bytes(m.data) != payload or m.is_extended_id:
                mismatches += 1
            b.send(can.Message(arbitration_id=0x321, data=bytes(m.data), is_extended_id=False), 0.1)
            r = a.recv(1.0)
            if r is None:
                continue
            rtts.append(time.perf_counter() - t0)
            pongs += 1
            if r.arbitration_id != 0x321 or bytes(r.data) != payload:
                mismatches += 1
        # kernel filter: b only accepts 0x123
        b.set_filters([{"can_id": 0x123, "can_mask": 0x7FF, "extended": False}])
        a.send(can.Message(arbitration_id=0x555, data=b"\x01", is_extended_id=False), 0.1)
        a.send(can.Message(arbitration_id=0x123, data=b"\x02", is_extended_id=False), 0.1)
        got = []
        m = b.recv(1.0)
        while m is not None:
            got.append(m.arbitration_id)
            m = b.recv(0.05)
        out.update(
            frames_sent=n_frames,
            frames_received=received,
            pongs=pongs,
            mismatches=mismatches,
            rtt=_percentiles_us(rtts),
            filter_received=got,
            filter_ok=got == [0x123],
        )
    finally:
        a.shutdown()
        b.shutdown()
    return out


# --- protocol ----------------------------------------------------------------------------------------


def emulator_node(period_s: float, time_scale: float) -> int:
    """The emulated arm + fake plant on socketcan vcan0 (like ``sim_backend.pucks.fake_plant_node``), with
    emulator time dilated by ``time_scale``: the plant, puck timers and safety checks (heartbeat 50 ms)
    see ``time_scale`` x the wall-clock time elapsed. The guest runs Python ~20x slower than the real
    host, so at 0.1 a 50 Hz guest loop is a 500 Hz loop in emulator time, as designed.

    stdin commands: those of ``fake_plant_node.serve_stdin_commands``. Prints ``READY`` first.
    """
    import threading

    from sim_backend.pucks.emulated_arm import EmulatedArm
    from sim_backend.pucks.fake_plant import FakePlant
    from sim_backend.pucks.fake_plant_node import serve_stdin_commands

    bus = open_bus("socketcan", CHANNEL)
    plant = FakePlant()
    arm = EmulatedArm(FramePort(bus), plant)
    stop = threading.Event()

    threading.Thread(target=serve_stdin_commands, args=(arm, stop), daemon=True).start()
    print("READY", flush=True)
    try:
        arm.run_forever(stop, on_step=lambda dt: plant.step(dt * time_scale), period_s=period_s)
    finally:
        bus.shutdown()
    return 0


class EmulatorProcess:
    """:func:`emulator_node` as a child process, driven via stdin.

    Like :class:`wamrt.bench.bus.FakeArmProcess`, plus a plant period and time dilation (the guest
    is slow) and timeouts on every read (a stuck child must not hang the VM until its wall-clock limit).
    """

    def __init__(self, period_s: float, time_scale: float, ready_timeout_s: float = 60.0) -> None:
        cmd = [sys.executable, str(Path(__file__).resolve()), "--emulator-node"]
        cmd += ["--emulator-period", str(period_s), "--time-scale", str(time_scale)]
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=str(PROJECT), bufsize=1
        )
        line = self._readline(ready_timeout_s)
        if line != "READY":
            self.close()
            raise RuntimeError(f"emulator did not start: {line!r}")

    @property
    def _stdout(self) -> IO[str]:
        assert self.proc.stdout is not None
        return self.proc.stdout

    def _readline(self, timeout_s: float) -> str:
        ready, _, _ = select.select([self._stdout], [], [], timeout_s)
        if not ready:
            raise TimeoutError(f"emulator silent for {timeout_s} s")
        return self._stdout.readline().strip()

    def command(self, line: str) -> None:
        """One command line (``press activate``, ``stats``...)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def stats(self, timeout_s: float = 10.0) -> dict[str, Any]:
        """The emulator's counters as a dict."""
        self.command("stats")
        return dict(json.loads(self._readline(timeout_s)))

    def close(self) -> int | None:
        """Stop the child; its exit code (None if it had to be killed)."""
        if self.proc.poll() is None:
            try:
                self.command("quit")
                return self.proc.wait(10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(10)
                return None
        return self.proc.returncode


def protocol_check(
    rate_hz: float, duration_s: float, emu_period_s: float, time_scale: float
) -> dict[str, Any]:
    """Host driver vs emulated pucks over socketcan vcan0; returns the figures (see module docstring)."""
    period = 1.0 / rate_hz
    out: dict[str, Any] = {
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "emulator_period_s": emu_period_s,
        "time_scale": time_scale,
    }
    t_spawn = time.monotonic()
    emu = EmulatorProcess(emu_period_s, time_scale)
    out["emulator_start_s"] = time.monotonic() - t_spawn
    _log(f"emulator ready after {out['emulator_start_s']:.2f} s")
    port = FramePort(open_bus("socketcan", CHANNEL))
    out["bus_class"] = type(port.bus).__name__
    scratch = Path(tempfile.mkdtemp(prefix="wamrt-vcan-"))
    log = BusLog(scratch / "host.log", CHANNEL)
    port.bus_log = log
    out["host_log"] = str(scratch / "host.log")
    try:
        cfg = HostConfig(
            reply_timeout_s=min(0.9 * period, 0.02), property_timeout_s=0.5, enumerate_wait_s=ENUMERATE_WAIT_S
        )
        host = HostDriver(port, cfg)
        candump = Candump(scratch / "candump.log")
        t0 = time.monotonic()
        info = host.startup()
        out["startup_s"] = time.monotonic() - t0
        log.flush()
        sniffed = candump.stop()
        traced = _frames(scratch / "host.log")
        out["trace"] = {
            "enumerate_wait_s": ENUMERATE_WAIT_S,
            "bus_log": traced,
            "candump": sniffed,
        }
        sniffed_n = "absent" if sniffed is None else len(sniffed)
        _log(f"start-up traced: {len(traced)} frames in the bus log, candump {sniffed_n}")
        out["startup"] = {
            "nodes": list(info.nodes),
            "woken": list(info.woken),
            "zeroed": info.zeroed,
            "safety_mode": int(info.safety_mode),
            "cts": list(info.cts),
            "ipnm": list(info.ipnm),
            "duration_s": info.duration_s,
        }
        _log(f"start-up done in {out['startup_s']:.2f} s: nodes {info.nodes}")
        # Window with exactly 6 frames per cycle (no safety polls), still idle: no heartbeat check yet.
        host.cfg.safety_poll_cycles = 0
        for _ in range(5):  # let the last safety poll's reply arrive
            host.cycle((0.0, 0.0))
            time.sleep(period)
        e0 = emu.stats()
        s0 = host.stats["frames_sent"]
        n_win = 50
        for _ in range(n_win):
            host.cycle((0.0, 0.0))
            time.sleep(period)
        time.sleep(0.2)  # quiet point: every frame of the window is on the host's socket by now
        e1 = emu.stats()
        # This cycle first drains the frames still queued on the host's socket, then collects its own
        # replies: afterwards host frames received == everything the emulator ever sent + this cycle's
        # on-time replies (lossless bus, no duplicates).
        last = host.cycle((0.0, 0.0))
        out["window"] = {
            "cycles": n_win,
            "host_sent": host.stats["frames_sent"] - s0,
            "emu_in": e1["frames_in"] - e0["frames_in"],
            "emu_out": e1["frames_out"] - e0["frames_out"],
            "host_received_total": host.stats["frames_received"],
            "host_sent_total": host.stats["frames_sent"],
            "emu_out_total": e1["frames_out"],
            "emu_in_total": e1["frames_in"],
            "last_cycle_replies": last.replies,
        }
        _log(f"6-frame window: {out['window']}")
        host.cfg.safety_poll_cycles = 20
        emu.command("press activate")
        active = host.wait_until_active(10.0, period)
        out["activated"] = active is not None
        if active is None:
            raise RuntimeError("arm did not become active")
        # Torque cycles at rate_hz with absolute deadlines, safety polls every 20 cycles (the heartbeat
        # check is live: no pauses from here on).
        m0 = {k: host.stats[k] for k in ("missing_replies", "late_replies", "duplicate_replies")}
        emu_t0 = emu.stats()["emulator_time_s"]
        n = max(1, round(duration_s * rate_hz))
        rtts: list[float] = []
        links = {s.value: 0 for s in LinkState}
        events: list[str] = []
        q2: list[float] = []
        overruns = 0
        t_start = time.monotonic()
        release = t_start
        for k in range(n):
            s = math.sin(2.0 * math.pi * k / rate_hz)
            r = host.cycle((0.3 + 0.2 * s, 0.05 * s))  # J2 always pushed forward: it must advance
            rtts.append(r.rtt_s)
            links[r.link.value] += 1
            q2.append(r.q[1])
            events.extend(f"{e.kind.value}:{e.value}" for e in r.events)
            release += period
            now = time.monotonic()
            if now < release:
                time.sleep(release - now)
            else:
                overruns += 1
                release += int((now - release) / period) * period
        elapsed = time.monotonic() - t_start
        host.cycle((0.0, 0.0))
        emu_end = emu.stats()
        # Whole-run accounting at a quiet point (idle first, so the pause trips no heartbeat fault).
        emu.command("press idle")
        time.sleep(0.3)
        e_final = emu.stats()
        last = host.cycle((0.0, 0.0))
        out["final"] = {
            "host_received_total": host.stats["frames_received"],
            "host_sent_total": host.stats["frames_sent"],
            "emu_out_total": e_final["frames_out"],
            "emu_in_total": e_final["frames_in"],
            "last_cycle_replies": last.replies,
        }
        out["cycles"] = {
            "n": n,
            "elapsed_s": elapsed,
            "achieved_hz": n / elapsed,
            "overruns": overruns,
            "links": links,
            "rtt": _percentiles_us(rtts),
            "q2_range": max(q2) - min(q2),
            "q2_advance": q2[-1] - q2[0],
            "emulator_s": emu_end["emulator_time_s"] - emu_t0,
            "events": events,
            **{k: host.stats[k] - v for k, v in m0.items()},
        }
        out["host_stats"] = dict(host.stats)
        out["host_errors"] = dict(host.errors)
        out["host_safety_mode"] = int(host.safety_mode) if host.safety_mode is not None else None
        out["emulator"] = emu_end
        out["emulator_active_at_end"] = emu_end["safety_mode"] == int(SafetyMode.ACTIVE)
        _log(f"{n} cycles in {elapsed:.2f} s, rtt {out['cycles']['rtt']}")
    finally:
        port.close()
        log.close()
        out["bus_log_dropped"] = log.dropped
        out["emulator_exit"] = emu.close()
    return out


def replay_check(host_log: str) -> dict[str, Any]:
    """``canplayer`` replays the first :data:`REPLAY_FRAMES` frames of the host's bus log onto vcan0 (the
    emulator has exited) while ``candump`` records: what comes back must be what the log holds."""
    exe = shutil.which("canplayer")
    if exe is None:
        return {"skipped": "can-utils not installed"}
    scratch = Path(tempfile.mkdtemp(prefix="wamrt-replay-"))
    head = scratch / "head.log"  # canplayer (2020.11) has no frame count: replay a file of the first frames
    with open(host_log) as f:
        head.write_text("".join(f.readline() for _ in range(REPLAY_FRAMES)))
    candump = Candump(scratch / "replayed.log")
    r = subprocess.run([exe, "-I", str(head), "-g", "1"], capture_output=True, text=True, timeout=60)
    got = candump.stop() or []
    want = _frames(head)
    return {
        "canplayer_rc": r.returncode,
        "canplayer_stderr": r.stderr[-500:],
        "replayed": [f[:2] for f in got],
        "logged": [f[:2] for f in want],
    }


def main(argv: list[str] | None = None) -> int:
    """Run both checks and print the ``WAMRT-RESULT`` line."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rate", type=float, default=50.0, help="torque cycle rate, Hz")
    ap.add_argument("--duration", type=float, default=2.0, help="seconds of torque cycles")
    ap.add_argument("--smoke-frames", type=int, default=200)
    ap.add_argument("--emulator-period", type=float, default=0.005, help="emulator plant/tick period, s")
    ap.add_argument("--time-scale", type=float, default=0.1, help="emulator s per wall-clock s")
    ap.add_argument("--skip-protocol", action="store_true")
    ap.add_argument("--emulator-node", action="store_true", help="run as the emulator child process")
    args = ap.parse_args(argv)
    if args.emulator_node:
        return emulator_node(args.emulator_period, args.time_scale)
    result: dict[str, Any] = {
        "kernel": platform.release(),
        "argv": sys.argv[1:],
        "in_vm": os.environ.get("WAMRT_IN_VM") == "1",
        "python": sys.version.split()[0],
        "python_can": can.__version__,
    }
    status = 0
    checks: list[tuple[str, Any]] = [("smoke", lambda: smoke_check(args.smoke_frames))]
    if not args.skip_protocol:
        checks.append(
            (
                "protocol",
                lambda: protocol_check(args.rate, args.duration, args.emulator_period, args.time_scale),
            )
        )

    def replay() -> dict[str, Any]:
        proto = result.get("protocol", {})
        if "host_log" not in proto:
            return {"skipped": "no protocol check"}
        return replay_check(proto["host_log"])

    checks.append(("replay", replay))
    for name, fn in checks:
        t0 = time.monotonic()
        try:
            result[name] = fn()
        except Exception as exc:
            status = 1
            result[name] = {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        result[name]["check_s"] = time.monotonic() - t0
        _log(f"{name} check done in {result[name]['check_s']:.1f} s")
    print(RESULT_PREFIX + json.dumps(result), flush=True)
    return status


if __name__ == "__main__":
    raise SystemExit(main())
