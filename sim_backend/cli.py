"""The emulator's one entry point: ``wamrt emulator`` and ``python -m sim_backend`` are this parser.

    wamrt emulator [--config F] [--scenario F] [--bus-log F.log] [--reply-log F.npz]
                   [--bus I] [--channel C] [--bus-port N] [--multicast-scope host|network]
                   [--drop P] [--cpu N] [--priority N] [--stdin] [--log-level L]

The bus comes from the configuration's ``[bus]`` table; ``--bus``, ``--channel``, ``--bus-port`` and
``--multicast-scope`` override it (the spelling of every command; ``--interface`` and ``--port`` are
refused with the new names). Without ``--stdin`` the emulator serves its Zenoh API (ground truth,
the pendant) and runs until SIGINT / SIGTERM. With ``--stdin`` (tests and benches) it serves no API,
prints ``READY`` once the bus is open and takes commands on stdin, one per line: ``press
activate|idle|estop|release``, ``drop <p>``, ``stats`` (one JSON line), ``quit``.
"""

from __future__ import annotations

import argparse
import logging
import sys
import threading
from typing import Any

from wamrt.settings import replace


def add_arguments(ap: argparse.ArgumentParser) -> None:
    """The emulator's options (module docstring)."""
    from wamrt.cli_args import Renamed, add_bus_arguments, number_in
    from wamrt.protocol.bus_log import BUS_LOG_HELP

    ap.add_argument("--config", help="configuration file (TOML)")
    ap.add_argument(
        "--scenario",
        help="scenario file (TOML): surface, friction, parameter set, start pose, dof, joint encoders",
    )
    ap.add_argument("--bus-log", metavar="FILE", help=BUS_LOG_HELP)
    ap.add_argument(
        "--reply-log",
        metavar="FILE.npz",
        help="on stop, write each position request's arrival, read and answer times and what the emulator "
        "did meanwhile (wamrt bench --target replies reads it)",
    )
    add_bus_arguments(ap)
    ap.add_argument("--interface", action=Renamed, new="--bus")
    ap.add_argument("--port", action=Renamed, new="--bus-port (--port is the dashboard's HTTP port)")
    ap.add_argument(
        "--drop", type=number_in(0.0, 1.0), default=0.0, help="probability of dropping a received frame"
    )
    ap.add_argument(
        "--cpu", type=int, default=-1, help="pin the thread answering the bus to this CPU (-1: no affinity)"
    )
    ap.add_argument(
        "--priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the thread answering the bus (0: none; Zenoh and the API stay ordinary)",
    )
    ap.add_argument("--stdin", action="store_true", help="commands on stdin, no Zenoh API (tests, benches)")


def run(args: argparse.Namespace) -> int:
    """Run the emulator with parsed options until stopped."""
    from sim_backend.node import EmulatorNode, EmulatorOptions
    from wamrt.cli_args import api_module, bus_overrides, stop_on_signals
    from wamrt.rt.realtime import apply_realtime, set_gil_switch_interval
    from wamrt.validate import load_config, load_scenario

    # --priority and --cpu apply to the thread answering the bus only (EmulatorNode.run); it gets the
    # interpreter back within 0.1 ms of a frame, not CPython's 5 ms. Memory is locked for the whole
    # process, from here on.
    if args.priority > 0 or args.cpu >= 0:
        for w in apply_realtime(0, -1, lock_memory=True):
            logging.warning("%s", w)
    set_gil_switch_interval(1e-4)
    cfg = load_config(args.config)
    bus = replace(cfg.bus, **bus_overrides(args))
    scenario = load_scenario(args.scenario)
    if args.scenario is None:
        scenario = type(scenario)(emulator=cfg.emulator)
    options = EmulatorOptions(
        bus.interface,
        bus.channel or None,
        bus.port or None,
        multicast_scope=bus.multicast_scope,
        drop_probability=args.drop,
        bus_log=args.bus_log,
        reply_log=args.reply_log,
        priority=args.priority,
        cpu=args.cpu,
    )
    node = EmulatorNode(scenario, options)
    if args.stdin:
        from sim_backend.pucks.fake_plant_node import serve_stdin_commands

        threading.Thread(target=serve_stdin_commands, args=(node.arm, node.stopping), daemon=True).start()
        print("READY", flush=True)
        try:
            node.run()
        finally:
            node.stop()
        return 0
    stop = stop_on_signals()
    api = api_module("emulator")
    server = api.serve(node, cfg) if api is not None else None
    node.start()
    logging.info("emulated WAM on bus %s", bus.interface)
    try:
        while not stop.wait(1.0):
            pass
    finally:
        # The API first: its publishers read the node, which must still be up while they stop.
        if server is not None:
            server.close()
        node.stop()
    return 0


def register(sub: Any) -> None:
    """``wamrt emulator``."""
    c = sub.add_parser("emulator", help="the PyBullet arm answering on the bus as a WAM")
    add_arguments(c)
    c.set_defaults(func=run)


def main(argv: list[str] | None = None) -> int:
    """``python -m sim_backend``: the same command as ``wamrt emulator``."""
    from wamrt.cli_args import add_log_level, setup_logging
    from wamrt.config import ConfigError

    ap = argparse.ArgumentParser(
        prog="python -m sim_backend",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_arguments(ap)
    add_log_level(ap)
    args = ap.parse_args(argv)
    setup_logging(args.log_level, "wamrt emulator")
    try:
        return run(args)
    except (ConfigError, OSError, ValueError) as e:
        for line in str(e).splitlines():
            print(f"python -m sim_backend: {line}", file=sys.stderr)
        return 1 if isinstance(e, OSError) else 2  # the exit codes of wamrt.cli
