"""The ``wamrt`` command line. Every command exits non-zero with a one-line reason on bad arguments or config.

Heavy modules (PyBullet, torch, Zenoh, viser) are imported inside the commands that need them, so
``wamrt --help`` and ``wamrt config`` stay fast.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from typing import Any

from wamrt.cli_args import positive, positive_int
from wamrt.config import ConfigError


class UsageError(Exception):
    """A bad argument combination (exit code 2)."""


def _print_json_or_table(result: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(result, indent=2))
        return
    for key, value in result.items():
        if isinstance(value, dict):
            inner = ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
            print(f"{key:>28}: {inner}")
        else:
            print(f"{key:>28}: {_fmt(value)}")


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


# -- commands ---------------------------------------------------------------------------------------------


def cmd_config(args: argparse.Namespace) -> int:
    import tomli_w

    from wamrt.config import load_config

    cfg = load_config(args.config)
    sys.stdout.write(tomli_w.dumps(cfg.to_table()))
    return 0


def cmd_token(args: argparse.Namespace) -> int:
    from wamrt.api.auth import read_or_create_token
    from wamrt.config import load_config

    cfg = load_config(args.config)
    print(read_or_create_token(cfg.auth.token_file))
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.target == "loop":
        import sys

        from wamrt.config import load_config
        from wamrt.rt.bench import run_loop_bench

        result = run_loop_bench(
            config=load_config(args.config),
            rate_hz=args.rate,
            duration_s=args.duration,
            reply_timeout_us=args.reply_timeout_us,
            soak=args.soak,
            progress=(lambda line: print(line, file=sys.stderr, flush=True)) if args.soak else None,
        )
    elif args.target == "failover":
        from wamrt.config import load_config
        from wamrt.rt.bench import run_failover_bench

        result = run_failover_bench(rate_hz=args.rate, repeats=args.repeats, config=load_config(args.config))
    elif args.target == "emulator":
        from sim_backend.bench import lockstep_cost

        result = lockstep_cost(period_s=1.0 / args.rate, cycles=max(100, int(args.duration * args.rate)))
    elif args.target == "bus":
        from wamrt.protocol.bench import run_bus_bench

        result = run_bus_bench(duration_s=args.duration, rate_hz=args.rate, interface="udp_multicast")
    elif args.target == "estimation":
        from wamrt.estimation.bench import run_all

        result = run_all()
    else:
        raise UsageError(f"unknown bench target {args.target!r}")
    _print_json_or_table(result, args.json)
    return 0


# -- parser -----------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="wamrt",
        description="Real-time impedance control of a planar Barrett WAM over the CAN puck protocol.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    c = sub.add_parser("config", help="print the effective configuration (TOML)")
    c.add_argument("--config", help="configuration file (TOML)")
    c.set_defaults(func=cmd_config)

    c = sub.add_parser("token", help="print the control token, creating it if missing")
    c.add_argument("--config", help="configuration file (TOML)")
    c.set_defaults(func=cmd_token)

    c = sub.add_parser(
        "bench",
        help="benchmarks: loop timing (vs cyclictest), emulator cost, bus round trips, estimator figures",
        description="loop: the daemon's period error and compute time against the emulator over "
        "udp_multicast, with cyclictest in the same run; failover: kill the emulator mid-run, time the "
        "daemon's fault and the recovery with a new emulator; emulator: lock-step cost of one control "
        "period; bus: host driver against the emulated pucks between processes; estimation: "
        "differentiator and adaptation figures.",
    )
    c.add_argument("--target", choices=("loop", "failover", "emulator", "bus", "estimation"), default="loop")
    c.add_argument("--rate", type=positive, default=500.0, help="control rate, Hz (default 500)")
    c.add_argument("--duration", type=positive, default=10.0, help="seconds (default 10)")
    c.add_argument(
        "--repeats", type=positive_int, default=3, help="failover target: emulator kills (default 3)"
    )
    c.add_argument("--json", action="store_true", help="print JSON")
    c.add_argument(
        "--soak",
        action="store_true",
        help="loop target: also sample the daemon's resident memory every 10 s (start/end/growth)",
    )
    c.add_argument(
        "--reply-timeout-us",
        type=positive,
        default=None,
        help="loop target: position-reply deadline, us (default: configured, at most 60%% of a period)",
    )
    c.add_argument(
        "--config",
        default=None,
        help="loop target: daemon configuration (TOML) to run with, e.g. [loop] warm_up = false "
        "(the bench sets rate, CPU, bus and compensator itself)",
    )
    c.set_defaults(func=cmd_bench)

    _register_optional(sub)
    return p


def _register_optional(sub: Any) -> None:
    """Commands whose modules register themselves (experiment, identify, train, daemon, ...)."""
    for module in (
        "wamrt.experiment.cli",
        "wamrt.rt.cli",
        "sim_backend.cli",
        "wamrt.api.cli",
        "dashboard.cli",
    ):
        try:
            mod = __import__(module, fromlist=["register"])
        except ModuleNotFoundError as e:
            if e.name is not None and module.startswith(e.name):
                continue
            raise
        register: Callable[[Any], None] = mod.register
        register(sub)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc: int = args.func(args)
        return rc
    except (ConfigError, UsageError, ValueError) as e:
        print(f"wamrt {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
