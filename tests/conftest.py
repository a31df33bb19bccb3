"""Test lanes. ``make test`` (CI) runs everything; ``make check`` runs what is neither ``process``,
``browser``, ``vcan`` nor ``slow`` (the inner loop: lint, types and unit tests in about a minute).

- ``process``: starts other processes or real-time loop threads, opens Zenoh sessions or buses between
  processes (the modules below are marked here, so a new test in them is too);
- ``browser``: headless Chromium; ``vcan``: real SocketCAN in a QEMU VM (both marked in their modules);
- ``slow``: single tests over ~3 s of computation (marked where they are defined).

The run ends by naming every test that skipped, grouped by reason, with its lane; with
``WAMRT_NO_SKIPS=1`` (set by ``.ci/run``: CI has every prerequisite) a skip fails the run.
"""

from __future__ import annotations

import os
from collections import defaultdict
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


LANES = ("process", "browser", "vcan", "slow")
NO_SKIPS_ENV = "WAMRT_NO_SKIPS"
_lanes_of: dict[str, str] = {}


def pytest_collection_finish(session: pytest.Session) -> None:
    for item in session.items:
        marks = [lane for lane in LANES if item.get_closest_marker(lane) is not None]
        _lanes_of[item.nodeid] = ", ".join(marks) or "unit"


def _skip_reason(report: pytest.TestReport) -> str:
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix("Skipped: ")
    return str(longrepr)


def skipped_by_reason(reports: list[pytest.TestReport]) -> dict[str, list[str]]:
    """Skipped test ids (with their lane) per reason."""
    by_reason: dict[str, list[str]] = defaultdict(list)
    for r in reports:
        if r.skipped and not hasattr(r, "wasxfail"):
            by_reason[_skip_reason(r)].append(f"{r.nodeid} [{_lanes_of.get(r.nodeid, 'unit')}]")
    return dict(by_reason)


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter, exitstatus: int) -> None:
    by_reason = skipped_by_reason(terminalreporter.stats.get("skipped", []))
    if not by_reason:
        return
    terminalreporter.section("skipped, by reason")
    for reason, tests in sorted(by_reason.items()):
        terminalreporter.write_line(f"{len(tests)} skipped: {reason}")
        for test in tests:
            terminalreporter.write_line(f"    {test}")
    if os.environ.get(NO_SKIPS_ENV) == "1":
        n = sum(map(len, by_reason.values()))
        terminalreporter.write_line(f"{NO_SKIPS_ENV}=1: {n} skipped tests fail this run", red=True)


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    if os.environ.get(NO_SKIPS_ENV) != "1":
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    if reporter is not None and skipped_by_reason(reporter.stats.get("skipped", [])) and exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
