"""Fixtures of the protocol tests."""

from __future__ import annotations

from collections.abc import Iterator

import lockstep_support
import pytest
from lockstep_support import LockStep, make_lockstep


@pytest.fixture
def lockstep() -> Iterator[LockStep]:
    """A started-nothing lock-step harness (host, emulated arm, fake plant, sniffer) on a private channel."""
    ls = make_lockstep()
    yield ls


@pytest.fixture(autouse=True)
def _close_harnesses() -> Iterator[None]:
    yield
    while lockstep_support.OPEN:
        lockstep_support.OPEN.pop().close()
