"""The browser tests' state watch tells a fault that followed a stall of the daemon (its loop skipped
releases just before) from any other fault: only the first is retried (``_retrying_a_stall``)."""

from __future__ import annotations

import json
from typing import Any

from tests.browser.conftest import StateWatch


class _Session:
    def declare_subscriber(self, key: str, cb: Any) -> None:
        return None


class _Sample:
    """A Zenoh sample's shape: ``payload.to_bytes()``."""

    def __init__(self, st: dict[str, Any]) -> None:
        self.payload = self
        self._b = json.dumps(st).encode()

    def to_bytes(self) -> bytes:
        return self._b


def _feed(w: StateWatch, rows: list[tuple[float, str, int]]) -> None:
    for t, mode, skipped in rows:
        w._on(_Sample({"t_cycle": t, "mode": mode, "loop": {"overruns": skipped}}))


def test_a_fault_right_after_skipped_releases_is_a_stall() -> None:
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(10.00, "active", 3), (10.10, "active", 3), (10.20, "active", 40), (10.21, "fault", 40)])
    assert w.fault_after_stall()


def test_a_fault_without_skipped_releases_is_not() -> None:
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(10.00, "active", 3), (10.10, "active", 3), (10.20, "active", 3), (10.21, "fault", 3)])
    assert not w.fault_after_stall()
    # a stall long before the fault does not count either
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(9.0, "active", 3), (9.1, "active", 30), (10.0, "active", 30), (10.5, "fault", 30)])
    assert not w.fault_after_stall()
    # and an active arm is no fault at all
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(10.0, "active", 3), (10.1, "active", 30)])
    assert not w.fault_after_stall()
