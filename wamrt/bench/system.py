"""An emulator + daemon pair as real processes on private ports (tests and ``wamrt telemetry-bench``).

The configuration is a temporary TOML: ``[bus] interface = "udp_multicast"`` on a free UDP port, the
daemon's Zenoh listener on a free loopback TCP port, the token file in the temporary directory.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from wamrt.config import load_config
from wamrt.ports import free_tcp_port, free_udp_port


def write_config(
    path: Path,
    *,
    arm: str = "wam0",
    zenoh_port: int,
    bus_port: int,
    token_file: Path,
    loop_rate_hz: float = 250.0,
    telemetry_hz: float = 100.0,
    connect: tuple[str, ...] = (),
    controller: str = "smc",
    extra: str = "",
) -> Path:
    path.write_text(
        f"""[bus]
interface = "udp_multicast"
port = {bus_port}

[loop]
rate_hz = {loop_rate_hz}
hold_cycles = {max(50, int(loop_rate_hz))}
reply_timeout_us = {min(2000.0, max(800.0, 0.5e6 / loop_rate_hz))}

[zenoh]
arm = "{arm}"
listen = ["tcp/127.0.0.1:{zenoh_port}"]
connect = {json.dumps(list(connect))}

[telemetry]
rate_hz = {telemetry_hz}

[auth]
token_file = "{token_file}"

[daemon]
reference = "hold"
controller = "{controller}"
{extra}
"""
    )
    return path


class LocalSystem:
    """``wamrt emulator`` and ``wamrt daemon`` subprocesses for one arm."""

    def __init__(
        self,
        workdir: Path,
        *,
        arm: str = "wam0",
        loop_rate_hz: float = 250.0,
        telemetry_hz: float = 100.0,
        connect: tuple[str, ...] = (),
        token_file: Path | None = None,
        controller: str = "smc",
        command: Sequence[str] = (sys.executable, "-m", "wamrt"),
    ) -> None:
        """``command``: how to run ``wamrt`` (e.g. an installed console script)."""
        self.command = tuple(command)
        self.dir = Path(workdir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.arm = arm
        self.zenoh_port = free_tcp_port()
        self.bus_port = free_udp_port()
        self.token_file = token_file or self.dir / "token"
        self.config_path = write_config(
            self.dir / f"{arm}.toml",
            arm=arm,
            zenoh_port=self.zenoh_port,
            bus_port=self.bus_port,
            token_file=self.token_file,
            loop_rate_hz=loop_rate_hz,
            telemetry_hz=telemetry_hz,
            connect=connect,
            controller=controller,
        )
        self.cfg = load_config(self.config_path)
        self.endpoint = f"tcp/127.0.0.1:{self.zenoh_port}"
        self.procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(self, timeout: float = 60.0) -> LocalSystem:
        from wamrt.api.auth import read_or_create_token

        read_or_create_token(str(self.token_file))
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        for kind in ("daemon", "emulator"):
            log = (self.dir / f"{self.arm}-{kind}.log").open("wb")
            self.procs[kind] = subprocess.Popen(
                [*self.command, kind, "--config", str(self.config_path)],
                stdout=log,
                stderr=subprocess.STDOUT,
                env=env,
            )
        return self

    def wait_ready(self, client: Any, timeout: float = 60.0) -> dict[str, Any]:
        """Wait until the daemon answers rpc/get out of ``disconnected`` and the emulator is alive."""
        keys = client.keys
        t_end = time.monotonic() + timeout
        last: Any = None
        while time.monotonic() < t_end:
            self.check_alive()
            alive = {
                str(r.ok.key_expr)
                for r in client.session.liveliness().get(f"{keys.prefix}/**", timeout=1)
                if r.ok
            }
            if keys.alive in alive and keys.sim_alive in alive:
                with contextlib.suppress(Exception):
                    ok, last = client.call("get", timeout=2.0)
                    if ok and last["mode"] != "disconnected":
                        return dict(last)
            time.sleep(0.2)
        raise TimeoutError(
            f"{self.arm}: system not ready within {timeout} s (last status {last}); logs: {self.logs()}"
        )

    def check_alive(self) -> None:
        for kind, p in self.procs.items():
            if p.poll() is not None:
                raise RuntimeError(f"{self.arm} {kind} exited with {p.returncode}: {self.logs()}")

    def logs(self) -> str:
        out = []
        for kind in self.procs:
            f = self.dir / f"{self.arm}-{kind}.log"
            with contextlib.suppress(OSError):
                out.append(f"--- {kind}\n" + f.read_text(errors="replace")[-3000:])
        return "\n".join(out)

    def pids(self) -> dict[str, int]:
        return {k: p.pid for k, p in self.procs.items()}

    def close(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=5)


def ensure_active(client: Any, timeout: float = 30.0) -> dict[str, Any]:
    """Reset any fault and press activate until the daemon reports ``active``."""
    t_end = time.monotonic() + timeout
    status: dict[str, Any] = {}
    while time.monotonic() < t_end:
        _ok, status = client.call("get")
        mode = status.get("mode")
        if mode == "active":
            return status
        if mode == "fault":
            client.call("reset_fault")
        elif mode == "idle":
            client.call("pendant", {"button": "activate"})
        time.sleep(0.3)
    raise TimeoutError(f"the arm did not become active within {timeout} s (last status {status})")
