"""``wamrt dashboard`` and ``wamrt demo`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from wamrt.cli_args import add_bus_arguments, bus_overrides, number_in, port, stop_on_signals

RATE = number_in(50.0, 1000.0, "Hz")


def cmd_dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import Dashboard
    from wamrt.api.auth import read_token
    from wamrt.validate import load_config

    cfg = load_config(args.config)
    token = None if args.read_only else read_token(cfg.auth.token_file)
    stop = stop_on_signals()
    dash = Dashboard(cfg, host=args.host, port=args.port, token=token)
    if dash.port != args.port:
        logging.warning("port %d was taken; serving on %d", args.port, dash.port)
    dash.start()
    mode = "read-only (no control token)" if token is None else "control"
    print(f"dashboard ({mode}): {dash.url}", flush=True)
    try:
        while not stop.wait(0.5):
            pass
    finally:
        dash.stop()
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    from dashboard.demo import run_demo

    return run_demo(
        bus=bus_overrides(args),
        rate_hz=args.rate,
        port=args.port,
        config=args.config,
        host=args.host,
        recover=not args.no_recover,
    )


def register(sub: Any) -> None:
    c = sub.add_parser("dashboard", help="the viser operator dashboard (talks to the daemon over Zenoh)")
    c.add_argument("--config", help="configuration file (TOML)")
    c.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    c.add_argument("--port", type=port, default=8080, help="HTTP port (default 8080)")
    c.add_argument("--read-only", action="store_true", help="never send control requests")
    c.set_defaults(func=cmd_dashboard)

    c = sub.add_parser(
        "demo",
        help="emulator + daemon + dashboard as three processes; prints the dashboard URL",
        description="Starts the PyBullet emulator, the control daemon and the dashboard as three processes "
        "(Zenoh on loopback, a fresh bus port), activates the arm through the emulator's pendant and runs "
        "the paper scenario in a loop with the SMC controller. Ctrl-C or SIGTERM stops all three.",
    )
    # Not python-can's virtual bus: it lives inside one process, the demo runs three.
    add_bus_arguments(
        c,
        interfaces=("auto", "socketcan", "udp_multicast"),
        port_help="udp_multicast UDP port (default: a fresh random one per run)",
    )
    c.add_argument("--rate", type=RATE, default=None, help="control rate, Hz (default: [loop] rate_hz)")
    c.add_argument("--port", type=port, default=8080, help="dashboard HTTP port (default 8080)")
    c.add_argument("--host", default="127.0.0.1", help="dashboard bind address (default 127.0.0.1)")
    c.add_argument("--config", help="configuration file (TOML) for the three processes")
    c.add_argument(
        "--no-recover", action="store_true", help="leave a fault standing (default: reset and re-activate)"
    )
    c.set_defaults(func=cmd_demo)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
