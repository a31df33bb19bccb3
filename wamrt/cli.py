"""The ``wamrt`` command line.

Exit codes: 0 done; 2 bad arguments or configuration, refused before anything starts (one line per
problem, each naming the option or the file and key); 1 a failure while running: an OS error (a missing
CAN device, a busy port, a file that cannot be written) as one line with its reason, or a run that did not
pass. Every command takes ``--log-level`` (debug | info | warning | error).

Heavy modules (PyBullet, torch, Zenoh, viser) are imported inside the commands that need them, so
``wamrt --help`` and ``wamrt config`` stay fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from wamrt.cli_args import add_log_level, setup_logging
from wamrt.config import ConfigError

# -- commands ---------------------------------------------------------------------------------------------


def cmd_config(args: argparse.Namespace) -> int:
    import json

    import tomli_w

    from wamrt.validate import load_config

    if args.check is not None and args.config is not None:
        raise ValueError("give --check FILE or --config FILE, not both")
    cfg = load_config(args.check or args.config, artifacts=True)
    if args.check is not None:
        print(f"{args.check}: valid")
    elif args.json:
        print(json.dumps(cfg.to_table(), indent=2))
    else:
        sys.stdout.write(tomli_w.dumps(cfg.to_table()))
    return 0


def cmd_token(args: argparse.Namespace) -> int:
    from wamrt.api.auth import read_or_create_token
    from wamrt.validate import load_config

    cfg = load_config(args.config)
    print(read_or_create_token(cfg.auth.token_file))
    return 0


def version() -> str:
    """The installed distribution's version (``importlib.metadata``)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return dist_version("wamrt")
    except PackageNotFoundError:
        return "unknown (not installed: pip install -e .)"


# -- parser -----------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="wamrt",
        description="Real-time impedance control of a planar Barrett WAM over the CAN puck protocol.",
    )
    p.add_argument("--version", action="version", version=f"wamrt {version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    c = sub.add_parser(
        "config",
        help="print the effective configuration (TOML), or check a file (--check)",
        description="Prints the configuration the processes would run with (the defaults, or FILE's values "
        "over them). --check FILE reports every problem of FILE (key paths and allowed choices; the "
        "daemon's model and compensator files are loaded too) and exits 0 only when it is valid.",
    )
    c.add_argument("--config", metavar="FILE", help="configuration file (TOML)")
    c.add_argument("--check", metavar="FILE", help="check FILE: every problem, exit 0 only when valid")
    c.add_argument("--json", action="store_true", help="print JSON instead of TOML")
    c.set_defaults(func=cmd_config)

    c = sub.add_parser("token", help="print the control token, creating it if missing")
    c.add_argument("--config", help="configuration file (TOML)")
    c.set_defaults(func=cmd_token)

    _register_optional(sub)
    for command in sub.choices.values():
        add_log_level(command)
    return p


def _register_optional(sub: Any) -> None:
    """Commands whose modules register themselves (experiment, identify, train, daemon, ...)."""
    for module in (
        "wamrt.experiment.cli",
        "wamrt.calibration.cli",
        "wamrt.rt.cli",
        "sim_backend.cli",
        "wamrt.api.cli",
        "dashboard.cli",
        "wamrt.bench.cli",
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
    setup_logging(args.log_level, f"wamrt {args.command}")
    try:
        rc: int = args.func(args)
        return rc
    except (ConfigError, ValueError) as e:
        _print_reason(args.command, e)
        return 2
    except OSError as e:
        _print_reason(args.command, e)
        return 1
    except KeyboardInterrupt:
        return 130


def _print_reason(command: str, e: BaseException) -> None:
    for line in str(e).splitlines() or [type(e).__name__]:
        print(f"wamrt {command}: {line}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
