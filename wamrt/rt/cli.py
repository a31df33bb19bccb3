"""``wamrt daemon``: the control daemon process (the emulator's command is :mod:`sim_backend.cli`)."""

from __future__ import annotations

import argparse
import logging
from typing import Any

from wamrt.cli_args import add_bus_arguments, api_module, bus_overrides, stop_on_signals
from wamrt.protocol.bus_log import BUS_LOG_HELP
from wamrt.settings import replace
from wamrt.validate import load_config
from wamrt.wire.modes import Mode


def cmd_daemon(args: argparse.Namespace) -> int:
    from wamrt.rt.realtime import keep_off_cpu, raise_helper_priority
    from wamrt.rt.service import make_daemon, open_bus_log, probe_bus
    from wamrt.rt.watchdog import LoopWatchdog

    cfg = load_config(args.config, artifacts=True)
    cfg = replace(cfg, bus=replace(cfg.bus, **bus_overrides(args)))
    # Before any other thread exists: Zenoh's runtime and the publisher process inherit this affinity.
    for warning in (keep_off_cpu(cfg.loop.cpu)[1], raise_helper_priority()):
        if warning:
            logging.warning("%s", warning)
    probe_bus(cfg)  # a missing CAN device is a one-line error here, not the loop's retries
    bus_log = open_bus_log(cfg, args.bus_log) if args.bus_log else None  # (its writer process too)
    daemon = make_daemon(cfg, bus_log=bus_log)
    stop = stop_on_signals()
    api = api_module("daemon")
    server = api.serve(daemon, cfg) if api is not None else None
    daemon.start()
    wd = LoopWatchdog(lambda: daemon.cycles if daemon.mode is not Mode.DISCONNECTED else daemon.seq)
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


def register(sub: Any) -> None:
    c = sub.add_parser("daemon", help="the control daemon (fixed-rate loop over the CAN puck protocol)")
    c.add_argument("--config", help="configuration file (TOML)")
    add_bus_arguments(c)
    c.add_argument("--bus-log", metavar="FILE", help=BUS_LOG_HELP)
    c.set_defaults(func=cmd_daemon)
