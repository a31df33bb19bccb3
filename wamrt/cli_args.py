"""Small helpers shared by the command modules: argparse value types with bounds, the options every command
spells the same way (``--bus``, the CAN interface, with its companions; ``--log-level``), and a stop event
set by SIGTERM / SIGINT."""

from __future__ import annotations

import argparse
import logging
import math
import signal
import threading
from collections.abc import Callable, Sequence
from typing import Any

from wamrt.config import BUS_INTERFACES, MULTICAST_SCOPES

LOG_LEVELS = ("debug", "info", "warning", "error")


def number_in(lo: float, hi: float, unit: str = "", lo_open: bool = False) -> Callable[[str], float]:
    """An argparse type: a finite float within [lo, hi] (or (lo, hi] with ``lo_open``), unit for messages."""
    suffix = f" {unit}" if unit else ""
    lo_text = "(" if lo_open else "["
    hi_text = "inf)" if math.isinf(hi) else f"{hi:g}]"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from e
        below = v <= lo if lo_open else v < lo
        if not math.isfinite(v) or below or v > hi:
            raise argparse.ArgumentTypeError(
                f"must be within {lo_text}{lo:g}, {hi_text}{suffix}, got {text!r}"
            )
        return v

    return parse


def positive(text: str) -> float:
    """An argparse type: a positive finite float."""
    return number_in(0.0, math.inf, lo_open=True)(text)


def positive_int(text: str) -> int:
    """An argparse type: an integer >= 1."""
    try:
        v = int(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from e
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {v}")
    return v


def port(text: str) -> int:
    """An argparse type: a TCP/UDP port number."""
    try:
        v = int(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from e
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be within 1..65535, got {v}")
    return v


def stop_on_signals() -> threading.Event:
    """An event set by SIGTERM or SIGINT (call from the main thread)."""
    stop = threading.Event()

    def handler(signum: int, frame: object) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)
    return stop


def api_module(kind: str) -> Any:
    """The Zenoh API module for ``kind`` (``daemon`` | ``emulator``: ``wamrt.api.<kind>_api``), or None while
    it is not installed."""
    import contextlib
    import importlib

    with contextlib.suppress(ModuleNotFoundError):
        return importlib.import_module(f"wamrt.api.{kind}_api")
    return None


def add_bus_arguments(
    ap: argparse.ArgumentParser,
    interfaces: Sequence[str] = BUS_INTERFACES,
    port_help: str = "udp_multicast UDP port (default: [bus] port)",
) -> None:
    """``--bus``, ``--channel``, ``--bus-port`` and ``--multicast-scope``: overrides of the configuration's
    ``[bus]`` table (None: keep the configured value)."""
    ap.add_argument(
        "--bus",
        choices=interfaces,
        default=None,
        help="CAN interface (default: [bus] interface; auto: socketcan on vcan0 if present, else "
        "udp_multicast)",
    )
    ap.add_argument("--channel", default=None, help="socketcan interface, multicast group or virtual channel")
    ap.add_argument("--bus-port", type=port, default=None, help=port_help)
    ap.add_argument("--multicast-scope", choices=MULTICAST_SCOPES, default=None, help="udp_multicast scope")


def bus_overrides(args: argparse.Namespace) -> dict[str, Any]:
    """The ``[bus]`` fields the options of :func:`add_bus_arguments` set (for ``settings.replace``)."""
    given = {
        "interface": args.bus,
        "channel": args.channel,
        "port": args.bus_port,
        "multicast_scope": args.multicast_scope,
    }
    return {k: v for k, v in given.items() if v is not None}


class Renamed(argparse.Action):
    """An option that was renamed: using it is an error naming the new spelling (exit 2)."""

    def __init__(self, option_strings: Sequence[str], dest: str, new: str = "", **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, nargs="?", help=argparse.SUPPRESS, **kwargs)

    def __call__(
        self, parser: argparse.ArgumentParser, ns: argparse.Namespace, values: Any, option: str | None = None
    ) -> None:
        parser.error(f"{option} {values or ''}".strip() + f": this option is now {self.new}")


def add_log_level(ap: argparse.ArgumentParser) -> None:
    """``--log-level`` (debug | info | warning | error, default info)."""
    ap.add_argument(
        "--log-level", choices=LOG_LEVELS, default="info", help="logging threshold (default info)"
    )


def setup_logging(level: str, name: str) -> None:
    """Log to stderr at ``level`` (one of :data:`LOG_LEVELS`) as ``<time> <name> <LEVEL> <message>``."""
    logging.basicConfig(
        level=getattr(logging, level.upper()),
        format=f"%(asctime)s {name} %(levelname)s %(message)s",
        force=True,
    )
