"""``wamrt record`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import signal
import threading
from typing import Any

from wamrt.cli_args import positive


def cmd_record(args: argparse.Namespace) -> int:
    from wamrt.api.record import record
    from wamrt.config import load_config

    if not args.out.endswith(".mcap"):
        raise ValueError(f"--out must name an .mcap file, got {args.out!r}")
    cfg = load_config(args.config)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    result = record(cfg, args.out, args.duration, key=args.key, stop=stop)
    total = sum(result["messages"].values())
    per_key = ", ".join(f"{k} {n}" for k, n in sorted(result["messages"].items())) or "nothing received"
    print(f"{result['out']}: {total} messages ({per_key})")
    return 0


def register(sub: Any) -> None:
    c = sub.add_parser("record", help="record all wam/** telemetry to MCAP (Foxglove, PlotJuggler)")
    c.add_argument("--out", required=True, help="output file (.mcap)")
    c.add_argument("--duration", type=positive, default=None, help="seconds (default: until Ctrl-C)")
    c.add_argument("--key", default="wam/**", help="key expression to record (default wam/**)")
    c.add_argument("--config", help="configuration file (TOML): [zenoh] endpoints")
    c.set_defaults(func=cmd_record)
