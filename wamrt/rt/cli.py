"""``wamrt daemon`` and ``wamrt emulator``: the two real-time processes."""

from __future__ import annotations

import argparse
import contextlib
import logging
from typing import Any

from wamrt.cli_args import stop_on_signals
from wamrt.config import load_config, load_scenario


def _api_hooks(kind: str) -> Any:
    """The Zenoh API module for ``kind`` (daemon | emulator), or None while it is not installed."""
    import importlib

    with contextlib.suppress(ModuleNotFoundError):
        return importlib.import_module(f"wamrt.api.{kind}_api")
    return None


def cmd_daemon(args: argparse.Namespace) -> int:
    from wamrt.rt.realtime import keep_off_cpu, raise_helper_priority
    from wamrt.rt.service import make_daemon, open_bus_log
    from wamrt.rt.watchdog import LoopWatchdog

    logging.basicConfig(level=logging.INFO, format="%(asctime)s wamrt daemon %(levelname)s %(message)s")
    cfg = load_config(args.config)
    # Before any other thread exists: Zenoh's runtime and the publisher process inherit this affinity.
    for warning in (keep_off_cpu(cfg.loop.cpu)[1], raise_helper_priority()):
        if warning:
            logging.warning("%s", warning)
    bus_log = open_bus_log(cfg, args.bus_log) if args.bus_log else None  # (its writer process too)
    daemon = make_daemon(cfg, bus_log=bus_log)
    stop = stop_on_signals()
    api = _api_hooks("daemon")
    server = api.serve(daemon, cfg) if api is not None else None
    daemon.start()
    wd = LoopWatchdog(lambda: daemon.cycle if daemon.mode != "disconnected" else daemon.seq)
    wd.start()
    from wamrt import native

    logging.info(
        "running at %.0f Hz on bus %s, hot path %s", cfg.loop.rate_hz, cfg.bus.interface, native.describe()
    )
    try:
        while not stop.wait(1.0):
            pass
    finally:
        wd.stop()
        daemon.stop()
        if server is not None:
            server.close()
        if bus_log is not None:
            bus_log.close()
            logging.info("bus log %s: %d frames, %d dropped", bus_log.path, bus_log.written, bus_log.dropped)
    return 0


def cmd_emulator(args: argparse.Namespace) -> int:
    from sim_backend.node import EmulatorNode, EmulatorOptions

    logging.basicConfig(level=logging.INFO, format="%(asctime)s wamrt emulator %(levelname)s %(message)s")
    from wamrt.rt.realtime import set_gil_switch_interval

    # The thread answering the bus gets the interpreter back within 0.1 ms of a frame, not CPython's 5 ms,
    # while the API's publishers run Python code (held cycles on the daemon's side otherwise).
    set_gil_switch_interval(1e-4)
    cfg = load_config(args.config)
    scenario = load_scenario(args.scenario)
    if args.scenario is None:
        scenario = type(scenario)(emulator=cfg.emulator)
    node = EmulatorNode(
        scenario,
        EmulatorOptions(
            cfg.bus.interface,
            cfg.bus.channel or None,
            cfg.bus.port or None,
            multicast_scope=cfg.bus.multicast_scope,
            bus_log=args.bus_log,
        ),
    )
    stop = stop_on_signals()
    api = _api_hooks("emulator")
    server = api.serve(node, cfg) if api is not None else None
    node.start()
    logging.info("emulated WAM on bus %s", cfg.bus.interface)
    try:
        while not stop.wait(1.0):
            pass
    finally:
        # The API first: its publishers read the node, which must still be up while they stop.
        if server is not None:
            server.close()
        node.stop()
    return 0


_BUS_LOG_HELP = (
    "write every frame sent and received to FILE with python-can's loggers (.log: candump's format, "
    "read by canplayer and log2asc; .asc, .blf, .csv, .trc also work); see docs/real-wam.md"
)


def register(sub: Any) -> None:
    c = sub.add_parser("daemon", help="the control daemon (fixed-rate loop over the CAN puck protocol)")
    c.add_argument("--config", help="configuration file (TOML)")
    c.add_argument("--bus-log", metavar="FILE", help=_BUS_LOG_HELP)
    c.set_defaults(func=cmd_daemon)
    c = sub.add_parser("emulator", help="the PyBullet arm answering on the bus as a WAM")
    c.add_argument("--config", help="configuration file (TOML)")
    c.add_argument(
        "--scenario",
        help="scenario file (TOML): surface, friction, parameter set, start pose, dof, joint encoders",
    )
    c.add_argument("--bus-log", metavar="FILE", help=_BUS_LOG_HELP)
    c.set_defaults(func=cmd_emulator)
