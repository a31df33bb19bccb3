"""``wamrt demo`` (= ``make run``): the emulator, the daemon and the dashboard as three processes.

Zenoh on loopback (the daemon listens on ``[zenoh] listen``, default ``tcp/127.0.0.1:7447``, or a free
loopback port when that one is taken; the emulator and the dashboard connect to it), a fresh random bus
port per run on ``udp_multicast``; the arm is activated through the emulator's pendant
(``wam/<arm>/sim/rpc/pendant``) and the daemon runs its default reference (``paper-loop``: the paper
scenario in a loop) with the SMC controller. Ctrl-C or SIGTERM stops all three within 2 s.

``DemoStack`` is the same thing as a context manager, for the browser tests and the benchmark.
"""

from __future__ import annotations

import contextlib
import json
import os
import random
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from wamrt.config import ConfigError, ProcessConfig
from wamrt.ports import free_tcp_port
from wamrt.settings import replace

PROCESSES = ("emulator", "daemon", "dashboard")
STOP_GRACE_S = 1.5
"""SIGTERM, then SIGKILL after this long (all three in parallel: the whole stop stays under 2 s)."""


def port_free(port: int, host: str = "127.0.0.1") -> bool:
    with socket.socket() as s:
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def free_port() -> int:
    """A free loopback TCP port (``wamrt.ports``: below the ephemeral range)."""
    return free_tcp_port()


def _endpoint_port(endpoint: str) -> int | None:
    try:
        return int(endpoint.rsplit(":", 1)[1])
    except (IndexError, ValueError):
        return None


def resolve_bus(bus: str) -> str:
    """``auto``: socketcan when ``vcan0`` exists, else udp_multicast. ``virtual`` cannot span processes."""
    if bus == "virtual":
        raise ConfigError(
            "--bus virtual: the virtual bus lives inside one process; the demo runs three "
            "(use udp_multicast or socketcan)"
        )
    if bus == "auto":
        return "socketcan" if Path("/sys/class/net/vcan0").exists() else "udp_multicast"
    return bus


EMULATOR_FIFO_PRIORITY = 70
"""The emulated arm stands in for hardware that a browser or a build cannot starve: its answering thread at
SCHED_FIFO below the daemon's loop (``[loop] priority``, 80) when permitted, as ``wamrt bench`` places it
(``wamrt emulator --priority``: that thread only, not Zenoh's)."""


def _die_with_parent() -> None:  # runs in the child between fork and exec
    """SIGTERM the child when the demo process dies, even by SIGKILL (Linux PR_SET_PDEATHSIG)."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)


def _emulator_priority() -> None:  # runs in the child between fork and exec
    _die_with_parent()
    with contextlib.suppress(OSError):
        os.nice(-5)  # where SCHED_FIFO is not permitted the whole emulator still goes before a browser


def _write_config(cfg: ProcessConfig, path: Path) -> None:
    import tomli_w

    path.write_text(tomli_w.dumps(cfg.to_table()))


def wait_http(
    url: str,
    timeout: float,
    alive: Callable[[], bool] = lambda: True,
    stop: threading.Event | None = None,
) -> bool:
    """True once ``url`` answers 200; False after ``timeout`` s, when ``alive()`` turns false (the server's
    process died) or when ``stop`` is set."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end and not (stop is not None and stop.is_set()):
        if not alive():
            return False
        with contextlib.suppress(OSError), urllib.request.urlopen(url, timeout=2.0) as r:
            if r.status == 200:
                return True
        time.sleep(0.2)
    return False


class DemoStack:
    """Emulator, daemon and dashboard as child processes (each in its own session, logs in ``workdir``)."""

    def __init__(
        self,
        cfg: ProcessConfig,
        bus: str = "auto",
        channel: str = "",
        rate_hz: float | None = None,
        port: int = 8080,
        host: str = "127.0.0.1",
        zenoh_port: int | None = None,
        workdir: Path | None = None,
        dashboard: bool = True,
        rt_emulator: bool = True,
        bus_port: int | None = None,
        emulator_args: tuple[str, ...] = (),
    ) -> None:
        """``bus_port``: the udp_multicast port (None: a fresh random one); ``emulator_args``: more options
        of ``wamrt emulator`` (e.g. ``--reply-log``)."""
        interface = resolve_bus(bus)
        if not port_free(port, host):
            raise ConfigError(f"dashboard port {port} is in use (choose another with --port)")
        listen = list(cfg.zenoh.listen) or ["tcp/127.0.0.1:7447"]
        if zenoh_port is None:
            zp = _endpoint_port(listen[0])
            zenoh_port = zp if zp is not None and port_free(zp) else free_port()
        self.zenoh_endpoint = f"tcp/127.0.0.1:{zenoh_port}"
        bus_cfg = replace(
            cfg.bus,
            interface=interface,
            channel=channel or cfg.bus.channel,
            port=(bus_port or random.randint(44000, 60000)) if interface == "udp_multicast" else cfg.bus.port,
        )
        loop = replace(cfg.loop, rate_hz=rate_hz) if rate_hz is not None else cfg.loop
        telemetry = cfg.telemetry
        if telemetry.rate_hz > loop.rate_hz:
            telemetry = replace(telemetry, rate_hz=loop.rate_hz)
        base = replace(cfg, bus=bus_cfg, loop=loop, telemetry=telemetry)
        self.cfg_daemon = replace(base, zenoh=replace(cfg.zenoh, listen=(self.zenoh_endpoint,), connect=()))
        # The emulator and the dashboard are Zenoh *clients* of the daemon's peer: a peer routes for its
        # clients, but not between two peers that connect to it (then the dashboard would not reach the
        # emulator's sim/truth and pendant, since those peers listen nowhere).
        self.cfg_client = replace(
            base, zenoh=replace(cfg.zenoh, mode="client", listen=(), connect=(self.zenoh_endpoint,))
        )
        self.host, self.port = host, port
        self.with_dashboard = dashboard
        self.rt_emulator = rt_emulator
        self.emulator_args = emulator_args
        self._tmp = None if workdir is not None else tempfile.TemporaryDirectory(prefix="wamrt-demo-")
        self.workdir = workdir if workdir is not None else Path(self._tmp.name)  # type: ignore[union-attr]
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: dict[str, IO[bytes]] = {}
        self.session: Any = None
        self.token = ""

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}"

    def log_path(self, name: str) -> Path:
        return self.workdir / f"{name}.log"

    def log_tail(self, name: str, lines: int = 15) -> str:
        try:
            return "\n".join(self.log_path(name).read_text(errors="replace").splitlines()[-lines:])
        except OSError:
            return ""

    def _spawn(self, name: str, args: list[str], config: Path) -> None:
        preexec = _emulator_priority if name == "emulator" and self.rt_emulator else _die_with_parent
        loop_cpu = self.cfg_daemon.loop.cpu
        if name != "daemon" and loop_cpu >= 0:
            others = os.sched_getaffinity(0) - {loop_cpu}
            if others:
                inner = preexec

                def preexec() -> None:  # the daemon's loop busy-waits on its CPU: keep off it
                    inner()
                    os.sched_setaffinity(0, others)

        log = self.log_path(name).open("wb")
        self._logs[name] = log
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.procs[name] = subprocess.Popen(
            [sys.executable, "-m", "wamrt", name, "--config", str(config), *args],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
            preexec_fn=preexec,
        )

    def start(self) -> None:
        from wamrt.api.auth import read_or_create_token

        self.token = read_or_create_token(self.cfg_daemon.auth.token_file)
        cd, cc = self.workdir / "daemon.toml", self.workdir / "client.toml"
        _write_config(self.cfg_daemon, cd)
        _write_config(self.cfg_client, cc)
        self._spawn("daemon", [], cd)
        # Clients can only open their sessions once the daemon listens.
        if not self._wait_zenoh(60.0):
            raise RuntimeError(
                f"the daemon does not listen on {self.zenoh_endpoint}:\n{self.log_tail('daemon')}"
            )
        rt = ["--priority", str(EMULATOR_FIFO_PRIORITY)] if self.rt_emulator else []
        self._spawn("emulator", [*rt, *self.emulator_args], cc)
        if self.with_dashboard:
            self._spawn("dashboard", ["--host", self.host, "--port", str(self.port)], cc)
        from dashboard.client import open_session

        self.session = open_session(self.cfg_client, "client")

    def _wait_zenoh(self, timeout: float) -> bool:
        port = _endpoint_port(self.zenoh_endpoint)
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            if self.dead() is not None:
                return False
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", port or 0), 0.5):
                return True
            time.sleep(0.1)
        return False

    def dead(self) -> str | None:
        """The name of a child that has exited, if any."""
        for name, p in self.procs.items():
            if p.poll() is not None:
                return name
        return None

    def query(self, key: str, request: dict[str, Any] | None = None, timeout: float = 2.0) -> dict[str, Any]:
        """One RPC (``wamrt.api.client.query``) as a dict with ``ok``; failures are ``ok: False``."""
        from wamrt.api.client import query

        payload = json.dumps(request).encode() if request is not None else None
        try:
            ok, body = query(self.session, key, payload, timeout)
        except Exception as e:  # no reply, zenoh errors
            return {"ok": False, "error": str(e)}
        return {**body, "ok": ok}

    def status(self) -> dict[str, Any]:
        return self.query(f"wam/{self.cfg_client.zenoh.arm}/rpc/get")

    def pendant(self, button: str) -> dict[str, Any]:
        return self.query(
            f"wam/{self.cfg_client.zenoh.arm}/sim/rpc/pendant", {"button": button, "token": self.token}
        )

    def wait_dashboard(self, timeout: float = 60.0, stop: threading.Event | None = None) -> bool:
        """Until the dashboard's HTTP port answers."""
        return wait_http(self.url, timeout, alive=lambda: self.dead() is None, stop=stop)

    def reset_fault(self) -> dict[str, Any]:
        self.pendant("release")
        return self.query(f"wam/{self.cfg_client.zenoh.arm}/rpc/reset_fault", {"token": self.token})

    def activate(self, timeout: float = 60.0, stop: threading.Event | None = None) -> str:
        """Wait for the daemon to reach the arm (mode idle), press activate; the final mode (or a reason).
        A fault on the way (e.g. a start-up stall of a loaded machine) is reset and activation retried."""
        t_end = time.monotonic() + timeout
        pressed_at = 0.0
        last = "no reply from the daemon"
        while time.monotonic() < t_end and not (stop is not None and stop.is_set()):
            dead = self.dead()
            if dead is not None:
                return f"{dead} exited (code {self.procs[dead].returncode})"
            st = self.status()
            mode = st.get("mode") if st.get("ok") else None
            if mode == "active":
                return "active"
            if mode == "fault":
                last = f"fault: {st.get('fault')}"
                self.reset_fault()
                pressed_at = 0.0
            elif mode == "idle" and time.monotonic() - pressed_at > 2.0:
                r = self.pendant("activate")
                pressed_at = time.monotonic()
                if not r.get("ok"):
                    last = f"pendant: {r.get('error')}"
            elif mode is not None:
                last = f"mode {mode}"
            else:
                last = str(st.get("error", last))
            time.sleep(0.2)
        return last

    def stop(self) -> float:
        """SIGTERM to all, SIGKILL after STOP_GRACE_S; returns the seconds it took."""
        t0 = time.monotonic()
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()
            self.session = None
        for p in self.procs.values():
            if p.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGTERM)
        deadline = t0 + STOP_GRACE_S
        for p in self.procs.values():
            try:
                p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(p.pid, signal.SIGKILL)
        for p in self.procs.values():
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(1.0)
        for f in self._logs.values():
            f.close()
        return time.monotonic() - t0

    def cleanup(self) -> None:
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> DemoStack:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
        self.cleanup()


def run_demo(
    bus: dict[str, Any] | None = None,
    rate_hz: float | None = None,
    port: int = 8080,
    config: str | None = None,
    host: str = "127.0.0.1",
    recover: bool = True,
) -> int:
    """``bus``: ``[bus]`` fields over the configuration's (``wamrt.cli_args.bus_overrides``; its ``port``
    is the udp_multicast port, a fresh random one when not given). ``recover``: reset a fault and
    re-activate (the emulator demo keeps moving; a real arm would not)."""
    from wamrt.validate import load_config

    cfg = load_config(config, artifacts=True)
    overrides = dict(bus or {})
    bus_port = overrides.pop("port", None)
    cfg = replace(cfg, bus=replace(cfg.bus, **overrides))
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    stack = DemoStack(
        cfg,
        bus=cfg.bus.interface,
        channel=cfg.bus.channel,
        rate_hz=rate_hz,
        port=port,
        host=host,
        bus_port=bus_port,
    )
    bus_desc = stack.cfg_daemon.bus.interface + (
        f" port {stack.cfg_daemon.bus.port}" if stack.cfg_daemon.bus.interface == "udp_multicast" else ""
    )
    print(
        f"wamrt demo: emulator, daemon and dashboard on bus {bus_desc}, Zenoh {stack.zenoh_endpoint}; "
        f"logs in {stack.workdir}",
        flush=True,
    )
    rc = 0
    try:
        stack.start()
        if not stack.wait_dashboard(stop=stop) and not stop.is_set():
            who = stack.dead() or "dashboard"
            print(f"wamrt demo: the {who} did not start:\n{stack.log_tail(who)}", file=sys.stderr)
            return 1
        result = stack.activate(stop=stop)
        if not stop.is_set():
            if result == "active":
                print("arm active (pendant), controller smc, reference paper-loop", flush=True)
            else:
                print(f"wamrt demo: the arm is not active ({result}); see {stack.workdir}", file=sys.stderr)
            print(f"dashboard: {stack.url}", flush=True)
            print("Ctrl-C stops the demo", flush=True)
        while not stop.wait(1.0):
            dead = stack.dead()
            if dead is not None:
                print(f"wamrt demo: the {dead} exited:\n{stack.log_tail(dead)}", file=sys.stderr)
                rc = 1
                break
            if recover:
                st = stack.status()
                if st.get("ok") and st.get("mode") == "fault":
                    print(f"wamrt demo: fault ({st.get('fault')}); resetting and re-activating", flush=True)
                    print(f"wamrt demo: {stack.activate(30.0, stop=stop)}", flush=True)
    finally:
        took = stack.stop()
        print(f"wamrt demo: stopped in {took:.2f} s", flush=True)
        stack.cleanup()
    return rc
