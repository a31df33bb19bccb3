"""Real processes for the API tests: ``wamrt emulator`` + ``wamrt daemon`` per arm on private ports."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import jsonschema
import pytest

from wamrt.api.client import Client
from wamrt.api.schemas import load_schema
from wamrt.bench.system import LocalSystem


class Collector:
    """Every sample on a key expression (decoded JSON), from a Zenoh callback."""

    def __init__(self, session: Any, key: str) -> None:
        self.lock = threading.Lock()
        self.items: list[tuple[float, str, dict[str, Any]]] = []
        self.sub = session.declare_subscriber(key, self._on)

    def _on(self, s: Any) -> None:
        msg = json.loads(s.payload.to_bytes())
        with self.lock:
            self.items.append((time.monotonic(), str(s.key_expr), msg))

    def snapshot(self) -> list[tuple[float, str, dict[str, Any]]]:
        with self.lock:
            return list(self.items)

    def clear(self) -> None:
        with self.lock:
            self.items.clear()

    def wait_for(self, pred: Any, timeout: float = 10.0) -> dict[str, Any]:
        t_end = time.monotonic() + timeout
        seen = 0
        while time.monotonic() < t_end:
            items = self.snapshot()
            for _, _, m in items[seen:]:
                if pred(m):
                    return m
            seen = len(items)
            time.sleep(0.02)
        raise TimeoutError("no matching sample")

    def close(self) -> None:
        self.sub.undeclare()


def validator(name: str) -> jsonschema.protocols.Validator:
    schema = load_schema(name)
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema)  # type: ignore[no-any-return]


# Module scope: each module's systems stop when it ends (a conftest in a directory without __init__.py has
# no package node, so "package" scope would keep two daemons and two emulators running for the whole session).
@pytest.fixture(scope="module")
def arm_a(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSystem]:
    """Arm ``wam0``: 500 Hz loop, 100 Hz telemetry (decimation 5)."""
    s = LocalSystem(
        tmp_path_factory.mktemp("arm_a"),
        arm="wam0",
        loop_rate_hz=500.0,
        telemetry_hz=100.0,
        controller="gravity",
    )
    s.start()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope="module")
def arm_b(arm_a: LocalSystem, tmp_path_factory: pytest.TempPathFactory) -> Iterator[LocalSystem]:
    """Arm ``wam1`` on its own bus port and Zenoh port, connected to arm A's daemon (one Zenoh network),
    sharing its token file; telemetry at the loop rate (every cycle is a snapshot)."""
    s = LocalSystem(
        tmp_path_factory.mktemp("arm_b"),
        arm="wam1",
        loop_rate_hz=500.0,
        telemetry_hz=500.0,
        connect=(arm_a.endpoint,),
        token_file=arm_a.token_file,
        controller="gravity",
    )
    s.start()
    try:
        yield s
    finally:
        s.close()


@pytest.fixture(scope="module")
def client_a(arm_a: LocalSystem) -> Iterator[Client]:
    with Client(arm_a.cfg) as c:
        arm_a.wait_ready(c, timeout=90.0)
        yield c


@pytest.fixture(scope="module")
def client_b(arm_b: LocalSystem) -> Iterator[Client]:
    with Client(arm_b.cfg) as c:
        arm_b.wait_ready(c, timeout=90.0)
        yield c
