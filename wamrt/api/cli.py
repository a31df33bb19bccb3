"""``wamrt record`` and ``wamrt replay`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import signal
import threading
from typing import Any

from wamrt.cli_args import positive, stop_on_signals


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
    if result["skipped"]:
        skipped = ", ".join(f"{k} {n}" for k, n in sorted(result["skipped"].items()))
        print(f"not recorded (RPC keys, non-JSON or malformed payloads): {skipped}")
    return 0


def cmd_replay(args: argparse.Namespace) -> int:
    from wamrt.api.replay import open_recording, parse_rate, parse_wait, replay
    from wamrt.config import load_config

    rate = parse_rate(args.rate)
    wait = parse_wait(args.wait)
    rec = open_recording(args.file)
    cfg = load_config(args.config)
    for topic, why in sorted(rec.left_out.items()):
        print(f"left out: {topic}: {why}")
    cut = ", cut off (no summary): replaying what is readable" if rec.truncated else ""
    print(
        f"{rec.path}: {rec.messages} messages, {rec.duration_s:.1f} s, {len(rec.topics)} topics{cut}; "
        f"replaying at x{rate:g}{' in a loop' if args.loop else ''} on {', '.join(cfg.zenoh.listen)}",
        flush=True,
    )
    stop = stop_on_signals()
    result = replay(
        cfg, rec.path, rate, loop=args.loop, wait_s=wait, stop=stop, say=lambda s: print(s, flush=True)
    )
    print(f"{result['messages']} messages published in {result['passes']} pass(es), {result['wall_s']:.1f} s")
    return 0


def register(sub: Any) -> None:
    c = sub.add_parser("record", help="record all wam/** telemetry to MCAP (Foxglove, PlotJuggler)")
    c.add_argument("--out", required=True, help="output file (.mcap)")
    c.add_argument("--duration", type=positive, default=None, help="seconds (default: until Ctrl-C)")
    c.add_argument("--key", default="wam/**", help="key expression to record (default wam/**)")
    c.add_argument("--config", help="configuration file (TOML): [zenoh] endpoints")
    c.set_defaults(func=cmd_record)

    c = sub.add_parser(
        "replay",
        help="republish a recording on Zenoh under its own keys, at its own pace (for the dashboard)",
    )
    c.add_argument("file", help="a recording (.mcap, from wamrt record)")
    c.add_argument("--rate", default="1.0", help="speed factor, > 0 (default 1.0: real time)")
    c.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    c.add_argument(
        "--wait", default="10", help="seconds to wait for a subscriber before starting (default 10; 0: none)"
    )
    c.add_argument("--config", help="configuration file (TOML): [zenoh] listen/connect, as the daemon's")
    c.set_defaults(func=cmd_replay)
