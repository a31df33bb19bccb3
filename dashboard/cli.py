"""``wamrt dashboard``, ``wamrt demo`` and ``wamrt dashboard-bench`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from typing import Any

from wamrt.cli_args import number_in, port, positive, stop_on_signals

RATE = number_in(50.0, 1000.0, "Hz")


def cmd_dashboard(args: argparse.Namespace) -> int:
    from dashboard.app import Dashboard
    from wamrt.api.auth import read_token
    from wamrt.config import load_config

    logging.basicConfig(level=logging.INFO, format="%(asctime)s wamrt dashboard %(levelname)s %(message)s")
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
        bus=args.bus,
        channel=args.channel,
        rate_hz=args.rate,
        port=args.port,
        config=args.config,
        host=args.host,
        recover=not args.no_recover,
    )


def cmd_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.target == "loop":
        from dashboard.loop_bench import browser_loop_bench, format_loop_result

        result = browser_loop_bench(
            rate_hz=args.rate or 1000.0,
            duration_s=args.duration or 60.0,
            segment_s=args.segment,
            browser_cpus=args.browser_cpus,
        )
        text = format_loop_result(result)
    else:
        from dashboard.bench import format_result, run_dashboard_bench

        result = run_dashboard_bench(
            trials=args.trials,
            cpu_window_s=args.duration or 10.0,
            loop_s=args.loop_duration,
            rate_hz=args.rate or 500.0,
        )
        text = format_result(result)
    print(json.dumps(result, indent=2) if args.json else text)
    return 0 if result.get("pass", False) else 1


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
    c.add_argument("--bus", choices=("auto", "socketcan", "udp_multicast", "virtual"), default="auto")
    c.add_argument("--channel", default="", help="bus channel (default: the interface's default)")
    c.add_argument("--rate", type=RATE, default=None, help="control rate, Hz (default: [loop] rate_hz)")
    c.add_argument("--port", type=port, default=8080, help="dashboard HTTP port (default 8080)")
    c.add_argument("--host", default="127.0.0.1", help="dashboard bind address (default 127.0.0.1)")
    c.add_argument("--config", help="configuration file (TOML) for the three processes")
    c.add_argument(
        "--no-recover", action="store_true", help="leave a fault standing (default: reset and re-activate)"
    )
    c.set_defaults(func=cmd_demo)

    c = sub.add_parser(
        "dashboard-bench",
        help="dashboard figures: GUI-to-state latency, dashboard CPU, loop timing with/without a browser",
    )
    c.add_argument(
        "--target",
        choices=("page", "loop"),
        default="page",
        help="page: the demo system with a browser (latency, CPU, loop in the demo); loop: wamrt bench's "
        "loop with the dashboard open / blank in a browser, interleaved (default page)",
    )
    c.add_argument("--trials", type=int, default=40, help="GUI changes timed (default 40)")
    c.add_argument(
        "--duration",
        type=positive,
        default=None,
        help="page: CPU window, s (default 10); loop: run, s (default 60)",
    )
    c.add_argument(
        "--segment", type=positive, default=5.0, help="loop: page open / blank segment, s (default 5)"
    )
    c.add_argument(
        "--loop-duration",
        type=positive,
        default=10.0,
        help="page: loop timing window with and without a browser, s (default 10)",
    )
    c.add_argument(
        "--browser-cpus",
        choices=("all", "others"),
        default="all",
        help="loop: Chromium on every CPU, or kept off the loop's (an isolated loop CPU); default all",
    )
    c.add_argument("--rate", type=RATE, default=None, help="control rate, Hz (default page 500, loop 1000)")
    c.add_argument("--json", action="store_true", help="print JSON")
    c.set_defaults(func=cmd_bench)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(0)
