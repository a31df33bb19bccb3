"""The browser tests' state watch tells a fault that came with a stall of the machine (a timing fault, or
any fault just after the daemon's loop skipped releases or held cycles for late replies) from any other
fault: only the first is retried (``_retrying_a_stall``)."""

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


def _feed(
    w: StateWatch, rows: list[tuple[float, str, int, int]], fault: str = "safety puck fault: velocity"
) -> None:
    for t, mode, skipped, held in rows:
        st = {"t_cycle": t, "mode": mode, "loop": {"overruns": skipped, "incomplete_cycles": held}}
        if mode == "fault":
            st["fault"] = fault
        w._on(_Sample(st))


def test_a_fault_right_after_skipped_releases_is_a_stall() -> None:
    w = StateWatch(_Session(), "wam0")
    _feed(
        w,
        [(10.00, "active", 3, 0), (10.10, "active", 3, 0), (10.20, "active", 40, 0), (10.21, "fault", 40, 0)],
    )
    assert w.fault_after_machine_stall()


def test_a_fault_right_after_held_cycles_is_a_stall() -> None:
    w = StateWatch(_Session(), "wam0")
    _feed(
        w,
        [(10.00, "active", 3, 5), (10.10, "active", 3, 5), (10.20, "active", 3, 12), (10.21, "fault", 3, 12)],
    )
    assert w.fault_after_machine_stall()


def test_a_timing_fault_is_a_stall_of_the_machine_itself() -> None:
    for fault in (
        "no position replies for 20 cycles",
        "no complete position reply for 21 cycles",
        "safety puck fault: heartbeat",
    ):
        w = StateWatch(_Session(), "wam0")
        _feed(w, [(10.00, "active", 3, 0), (10.10, "active", 3, 0), (10.21, "fault", 3, 0)], fault=fault)
        assert w.fault_after_machine_stall(), fault


def test_another_fault_without_a_stall_is_not() -> None:
    w = StateWatch(_Session(), "wam0")
    _feed(
        w, [(10.00, "active", 3, 5), (10.10, "active", 3, 5), (10.20, "active", 3, 5), (10.21, "fault", 3, 5)]
    )
    assert not w.fault_after_machine_stall()
    # a stall long before the fault does not count either
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(9.0, "active", 3, 0), (9.1, "active", 30, 9), (10.0, "active", 30, 9), (10.5, "fault", 30, 9)])
    assert not w.fault_after_machine_stall()
    # nor a torque fault the controller caused
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(10.0, "active", 3, 0), (10.21, "fault", 3, 0)], fault="safety puck fault: torque")
    assert not w.fault_after_machine_stall()
    # and an active arm is no fault at all
    w = StateWatch(_Session(), "wam0")
    _feed(w, [(10.0, "active", 3, 0), (10.1, "active", 30, 9)])
    assert not w.fault_after_machine_stall()
