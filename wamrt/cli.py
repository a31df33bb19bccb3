"""The ``wamrt`` command line. Every command exits non-zero with a one-line reason on bad arguments or config.

Heavy modules (PyBullet, torch, Zenoh, viser) are imported inside the commands that need them, so
``wamrt --help`` and ``wamrt config`` stay fast.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

from wamrt.config import ConfigError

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
    try:
        rc: int = args.func(args)
        return rc
    except (ConfigError, ValueError) as e:
        print(f"wamrt {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
