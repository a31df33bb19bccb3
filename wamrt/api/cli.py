"""``wamrt record`` and ``wamrt telemetry-bench`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import json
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


def cmd_telemetry_bench(args: argparse.Namespace) -> int:
    from wamrt.api import bench

    result: dict[str, Any]
    if args.target == "rate":
        result = bench.rate_bench(args.duration, args.telemetry_rate, args.rate)
    elif args.target == "interleaved":
        result = bench.interleaved_impact_bench(args.rate, args.duration, args.segment)
    else:
        result = bench.loop_impact_bench(args.rate, args.duration, args.repeat, args.publisher)
    print(json.dumps(result, indent=2))
    return 0


def register(sub: Any) -> None:
    c = sub.add_parser("record", help="record all wam/** telemetry to MCAP (Foxglove, PlotJuggler)")
    c.add_argument("--out", required=True, help="output file (.mcap)")
    c.add_argument("--duration", type=positive, default=None, help="seconds (default: until Ctrl-C)")
    c.add_argument("--key", default="wam/**", help="key expression to record (default wam/**)")
    c.add_argument("--config", help="configuration file (TOML): [zenoh] endpoints")
    c.set_defaults(func=cmd_record)

    c = sub.add_parser(
        "telemetry-bench",
        help="telemetry benchmarks: state rate and seq accounting; loop period error with telemetry on/off",
        description="rate: emulator + daemon processes, a subscriber counts wam/<arm>/state for --duration s "
        "(rate, seq gaps, latency). loop: run_loop_bench twice, telemetry off vs published at the loop rate "
        "(--rate) to a subscriber process; prints both period-error p99 and the ratio. interleaved: one run, "
        "publishing at the loop rate switched on and off every --segment s, percentiles pooled per state.",
    )
    c.add_argument("--target", choices=("rate", "loop", "interleaved"), default="rate")
    c.add_argument("--segment", type=positive, default=1.0, help="interleaved: seconds per on/off segment")
    c.add_argument("--duration", type=positive, default=30.0, help="seconds per run (default 30)")
    c.add_argument("--rate", type=positive, default=500.0, help="control loop rate, Hz (default 500)")
    c.add_argument("--telemetry-rate", type=positive, default=100.0, help="rate target: state rate, Hz")
    c.add_argument("--repeat", type=int, default=1, help="loop target: off/on pairs (median reported)")
    c.add_argument(
        "--publisher",
        choices=("process", "thread", "both"),
        default=None,
        help="loop target: state publisher (default: the daemon's, WAMRT_TELEMETRY_PUBLISHER or process); "
        "both: off, thread and process in each repeat",
    )
    c.set_defaults(func=cmd_telemetry_bench)
