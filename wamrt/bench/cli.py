"""``wamrt bench``, ``wamrt telemetry-bench`` and ``wamrt dashboard-bench`` (registered by ``wamrt.cli``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from wamrt.cli_args import number_in, positive, positive_int

RATE = number_in(50.0, 1000.0, "Hz")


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


def _store(result: dict[str, Any], path: str | None) -> None:
    """Write ``result`` with its provenance (commit, date, command, machine) to ``path`` (JSON), if given."""
    if path is None:
        return
    from wamrt.experiment.provenance import provenance

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({**result, "provenance": provenance()}, indent=2, allow_nan=True) + "\n")


def cmd_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.out is not None and Path(args.out).is_dir():
        raise ValueError(f"--out {args.out}: a directory; name the JSON file to write")
    if args.target == "loop":
        import sys

        from wamrt.bench.loop import run_loop_bench
        from wamrt.validate import load_config

        result = run_loop_bench(
            config=load_config(args.config, artifacts=True),
            rate_hz=args.rate,
            duration_s=args.duration,
            reply_timeout_us=args.reply_timeout_us,
            soak=args.soak,
            progress=(lambda line: print(line, file=sys.stderr, flush=True)) if args.soak else None,
        )
    elif args.target == "failover":
        from wamrt.bench.loop import run_failover_bench
        from wamrt.validate import load_config

        cfg = load_config(args.config, artifacts=True)
        result = run_failover_bench(rate_hz=args.rate, repeats=args.repeats, config=cfg)
    elif args.target == "estop":
        from wamrt.bench.estop import run_estop_bench
        from wamrt.validate import load_config

        cfg = load_config(args.config, artifacts=True)
        result = run_estop_bench(rate_hz=args.rate, repeats=args.repeats, config=cfg)
    elif args.target == "replies":
        import sys

        from wamrt.bench.replies import format_result, run_replies_bench
        from wamrt.validate import load_config

        result = run_replies_bench(
            rate_hz=args.rate,
            duration_s=args.duration,
            config=load_config(args.config, artifacts=True),
            dashboard=args.dashboard,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
        _store(result, args.out)
        print(json.dumps(result, indent=2) if args.json else format_result(result))
        return 0
    elif args.target == "stall":
        from wamrt.bench.stall import format_result as format_stall
        from wamrt.bench.stall import run_stall_bench
        from wamrt.validate import load_config

        result = run_stall_bench(
            stall_ms=args.stall_ms,
            repeats=args.repeats,
            rate_hz=args.rate,
            config=load_config(args.config, artifacts=True),
        )
        _store(result, args.out)
        print(json.dumps(result, indent=2) if args.json else format_stall(result))
        return 0
    elif args.target == "emulator":
        from wamrt.bench.emulator import lockstep_cost

        result = lockstep_cost(period_s=1.0 / args.rate, cycles=max(100, int(args.duration * args.rate)))
    elif args.target == "bus":
        from wamrt.bench.bus import run_bus_bench

        result = run_bus_bench(duration_s=args.duration, rate_hz=args.rate, interface="udp_multicast")
    elif args.target == "estimation":
        from wamrt.bench.estimation import run_all

        result = run_all()
    else:
        raise ValueError(f"unknown bench target {args.target!r}")
    _store(result, args.out)
    _print_json_or_table(result, args.json)
    return 0


def cmd_telemetry_bench(args: argparse.Namespace) -> int:
    from wamrt.bench import telemetry as bench

    result: dict[str, Any]
    if args.target == "rate":
        result = bench.rate_bench(args.duration, args.telemetry_rate, args.rate)
    elif args.target == "interleaved":
        result = bench.interleaved_impact_bench(args.rate, args.duration, args.segment)
    else:
        result = bench.loop_impact_bench(args.rate, args.duration, args.repeat, args.publisher)
    _print_json_or_table(result, args.json)
    return 0


def cmd_dashboard_bench(args: argparse.Namespace) -> int:
    result: dict[str, Any]
    if args.target == "loop":
        from wamrt.bench.dashboard_loop import browser_loop_bench, format_loop_result

        result = browser_loop_bench(
            rate_hz=args.rate or 1000.0,
            duration_s=args.duration or 60.0,
            segment_s=args.segment,
            browser_cpus=args.browser_cpus,
        )
        text = format_loop_result(result)
    else:
        from wamrt.bench.dashboard import format_result, run_dashboard_bench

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
    c = sub.add_parser(
        "bench",
        help="benchmarks: loop timing (vs cyclictest), emulator cost, bus round trips, estimator figures",
        description="loop: the daemon's period error and compute time against the emulator over "
        "udp_multicast, with cyclictest in the same run; failover: kill the emulator mid-run, time the "
        "daemon's fault and the recovery with a new emulator; replies: the emulator's position-reply latency "
        "in the live stack (make run's processes) and the slow replies' causes, with cyclictest and a "
        "stall monitor on every CPU; stall: stop the live stack's emulator for --stall-ms (shorter than the "
        "daemon's hold) --repeats times: held cycles beyond the stall's own and faults; emulator: lock-step "
        "cost of one control "
        "period; bus: host driver against the emulated pucks between processes; estimation: "
        "differentiator and adaptation figures.",
    )
    c.add_argument(
        "--target",
        choices=("loop", "failover", "estop", "replies", "stall", "emulator", "bus", "estimation"),
        default="loop",
    )
    c.add_argument("--rate", type=positive, default=500.0, help="control rate, Hz (default 500)")
    c.add_argument("--duration", type=positive, default=10.0, help="seconds (default 10)")
    c.add_argument(
        "--repeats",
        type=positive_int,
        default=3,
        help="failover: emulator kills; estop: E-stops; stall: stalls (default 3)",
    )
    c.add_argument(
        "--stall-ms",
        type=number_in(1.0, 1000.0, "ms"),
        default=30.0,
        help="stall target: how long the emulator is stopped each time, ms (default 30)",
    )
    c.add_argument("--json", action="store_true", help="print JSON")
    c.add_argument(
        "--out",
        metavar="FILE",
        default=None,
        help="also write the result as JSON to FILE, with its provenance (commit, date, command, machine)",
    )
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
    c.add_argument(
        "--dashboard",
        action="store_true",
        help="replies target: the dashboard runs too, shown by a headless Chromium",
    )
    c.set_defaults(func=cmd_bench)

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
        help="loop target: state publisher (default: the configuration's [telemetry] publisher); "
        "both: off, thread and process in each repeat",
    )
    c.add_argument("--json", action="store_true", help="print JSON")
    c.set_defaults(func=cmd_telemetry_bench)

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
    c.set_defaults(func=cmd_dashboard_bench)
