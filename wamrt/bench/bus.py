"""Bus benchmark: the host driver against the emulated pucks in another process.

    python -m wamrt.bench.bus --duration 60 --rate 500

:func:`run_bus_bench` spawns ``python -m sim_backend.pucks.fake_plant_node`` on a private udp_multicast port,
runs start-up, activates the arm through the emulator's pendant, then cycles at ``rate_hz`` with absolute
deadlines and reports frames/s, round-trip (GET P -> fourth reply) percentiles, losses and protocol errors.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import random
import subprocess
import sys
import time
from types import TracebackType
from typing import IO, Any

from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.host_driver import HostConfig, HostDriver
from wamrt.stats import percentile_sorted

PYBULLET_EMULATOR = "sim_backend"
"""``FakeArmProcess(module=PYBULLET_EMULATOR)``: the PyBullet emulator (``wamrt emulator``'s own command)."""


class FakeArmProcess:
    """An emulated arm as a child process, driven through its stdin (``press``, ``drop``, ``stats``,
    ``quit``): by default ``python -m sim_backend.pucks.fake_plant_node``; ``module`` selects another node
    with the same stdin protocol (:data:`PYBULLET_EMULATOR`: ``python -m sim_backend --stdin``, the
    PyBullet emulator)."""

    def __init__(
        self,
        interface: str = "udp_multicast",
        port: int | None = None,
        drop: float = 0.0,
        module: str = "sim_backend.pucks.fake_plant_node",
        extra_args: tuple[str, ...] = (),
    ) -> None:
        self.interface = interface
        self.port = port or random.randint(44000, 60000)
        cmd = [sys.executable, "-m", module, "--bus", interface]
        cmd += ["--bus-port", str(self.port), "--drop", str(drop), *extra_args]
        if module == PYBULLET_EMULATOR:
            cmd.append("--stdin")
        self.proc = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=dict(os.environ)
        )
        line = self._stdout.readline().strip()
        if line != "READY":
            self.close()
            raise RuntimeError(f"emulator did not start: {line!r}")

    @property
    def _stdout(self) -> IO[str]:
        assert self.proc.stdout is not None
        return self.proc.stdout

    def command(self, line: str) -> None:
        """Send one command line (``press activate``, ``drop 0.01``...)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def press(self, button: str) -> None:
        """Pendant button."""
        self.command(f"press {button}")

    def stats(self) -> dict[str, Any]:
        """The emulator's counters (frames in/out, drops, protocol errors per kind, safety mode)."""
        self.command("stats")
        return dict(json.loads(self._stdout.readline()))

    def close(self) -> None:
        """Stop the child."""
        if self.proc.poll() is None:
            try:
                self.command("quit")
                self.proc.wait(5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(5)

    def __enter__(self) -> FakeArmProcess:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def run_bus_bench(
    duration_s: float, rate_hz: float = 500.0, interface: str = "udp_multicast"
) -> dict[str, Any]:
    """Run the host driver for ``duration_s`` at ``rate_hz`` against the emulated pucks in another process.

    Returns frames_per_s (host sent + received), rtt_p50_us / rtt_p99_us / rtt_max_us, cycles, missing
    replies, loss ratio, late replies, overruns, start-up time and protocol errors of both sides.
    """
    if interface not in ("udp_multicast", "socketcan", "auto"):
        raise ValueError("the bench needs an inter-process bus: udp_multicast, socketcan or auto")
    period = 1.0 / rate_hz
    with FakeArmProcess(interface) as arm:
        port = FramePort(open_bus(interface, port=arm.port))
        try:
            host = HostDriver(port, HostConfig(reply_timeout_s=min(0.8 * period, 0.005)))
            t0 = time.monotonic()
            info = host.startup()
            startup_s = time.monotonic() - t0
            arm.press("activate")
            if host.wait_until_active(5.0, period) is None:
                raise RuntimeError("arm did not activate")
            n_cycles = max(1, int(duration_s * rate_hz))
            rtts = [0.0] * n_cycles
            sent0, recv0 = host.stats["frames_sent"], host.stats["frames_received"]
            miss0 = host.stats["missing_replies"]
            overruns = 0
            t_start = time.monotonic()
            release = t_start
            for k in range(n_cycles):
                rtts[k] = host.cycle((0.0, 0.0)).rtt_s
                release += period
                now = time.monotonic()
                if now < release:
                    time.sleep(release - now)
                else:
                    missed = int((now - release) / period)
                    overruns += 1
                    release += missed * period
            elapsed = time.monotonic() - t_start
            emu = arm.stats()
        finally:
            port.close()
    ok = sorted(r for r in rtts if not math.isnan(r))
    frames = host.stats["frames_sent"] - sent0 + host.stats["frames_received"] - recv0
    missing = host.stats["missing_replies"] - miss0
    return {
        "interface": interface,
        "rate_hz": rate_hz,
        "duration_s": elapsed,
        "startup_s": startup_s,
        "startup_zeroed": info.zeroed,
        "cycles": n_cycles,
        "frames_per_s": frames / elapsed,
        "frames_per_cycle": frames / n_cycles,
        "rtt_p50_us": percentile_sorted(ok, 0.5) * 1e6,
        "rtt_p99_us": percentile_sorted(ok, 0.99) * 1e6,
        "rtt_max_us": (ok[-1] if ok else math.nan) * 1e6,
        "incomplete_cycles": n_cycles - len(ok),
        "missing_replies": missing,
        "loss_ratio": missing / (4 * n_cycles),
        "late_replies": host.stats["late_replies"],
        "overruns": overruns,
        "host_protocol_errors": dict(host.errors),
        "emulator_protocol_errors": emu["errors"],
        "emulator_safety_mode": emu["safety_mode"],
    }


def main(argv: list[str] | None = None) -> int:
    """CLI: print the benchmark result as JSON."""
    ap = argparse.ArgumentParser(description="WAM CAN bus benchmark (host driver vs emulated pucks)")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds of cycling")
    ap.add_argument("--rate", type=float, default=500.0, help="cycle rate, Hz")
    ap.add_argument("--bus", default="udp_multicast", help="CAN interface")
    args = ap.parse_args(argv)
    print(json.dumps(run_bus_bench(args.duration, args.rate, args.bus), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
