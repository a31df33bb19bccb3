"""Small helpers shared by the command modules: argparse value types with bounds, and a stop event set by
SIGTERM / SIGINT."""

from __future__ import annotations

import argparse
import math
import signal
import threading
from collections.abc import Callable
from typing import Any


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
