"""Test lanes. ``make test`` (CI) runs everything; ``make check`` runs what is neither ``process``,
``browser``, ``vcan`` nor ``slow`` (the inner loop: lint, types and unit tests in about a minute).

- ``process``: starts other processes or real-time loop threads, opens Zenoh sessions or buses between
  processes (the modules below are marked here, so a new test in them is too);
- ``browser``: headless Chromium; ``vcan``: real SocketCAN in a QEMU VM (both marked in their modules);
- ``slow``: single tests over ~3 s of computation (marked where they are defined).
"""

from __future__ import annotations

from pathlib import Path

import pytest

PROCESS_MODULES = frozenset(
    {
        "api/test_fuzz.py",
        "api/test_payloads.py",
        "api/test_publisher.py",
        "api/test_replay.py",
        "api/test_system.py",
        "api/test_two_arms.py",
        "dashboard/test_bench_budget.py",
        "dashboard/test_dashboard_fake.py",
        "dashboard/test_demo.py",
        "experiment/test_fidelity.py",
        "foundation/test_cli.py",
        "protocol/test_bus_log.py",
        "protocol/test_startup_trace.py",
        "protocol/test_udp_scope.py",
        "protocol/test_udp_two_process.py",
        "protocol/test_udp_variants.py",
        "rt/test_bench_cyclictest.py",
        "rt/test_daemon_loop.py",
        "rt/test_emulator_restart.py",
        "rt/test_realtime.py",
        "rt/test_scheduler.py",
        "rt/test_systemd_units.py",
    }
)
"""Paths under tests/ of the modules whose tests are ``process`` tests."""

TESTS = Path(__file__).resolve().parent


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        rel = item.path.resolve().relative_to(TESTS).as_posix()
        if rel in PROCESS_MODULES:
            item.add_marker(pytest.mark.process)
