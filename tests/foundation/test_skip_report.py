"""The end of a test run: every skipped test named under its reason, with its lane; a skip fails the run
when ``WAMRT_NO_SKIPS=1`` (CI)."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ("pytester",)

CONFTEST = Path(__file__).resolve().parents[1] / "conftest.py"

PROBE = """
import pytest

def test_runs():
    pass

@pytest.mark.slow
def test_needs_a_widget():
    pytest.skip("no widget here")

@pytest.mark.skipif(True, reason="no gadget here")
def test_needs_a_gadget():
    pass
"""


@pytest.mark.process
def test_skips_are_listed_by_reason_and_fail_only_when_asked(
    pytester: pytest.Pytester, monkeypatch: pytest.MonkeyPatch
) -> None:
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makepyfile(test_probe=PROBE)
    monkeypatch.delenv("WAMRT_NO_SKIPS", raising=False)
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    assert r.ret == 0
    r.stdout.fnmatch_lines(
        [
            "*skipped, by reason*",
            "1 skipped: no gadget here",
            "    test_probe.py::test_needs_a_gadget [unit]",
            "1 skipped: no widget here",
            "    test_probe.py::test_needs_a_widget [slow]",
        ]
    )
    monkeypatch.setenv("WAMRT_NO_SKIPS", "1")
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider")
    assert r.ret == pytest.ExitCode.TESTS_FAILED
    r.stdout.fnmatch_lines(["*WAMRT_NO_SKIPS=1: 2 skipped tests fail this run*"])
    r = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-k", "runs")
    assert r.ret == 0, "a run without skips passes under WAMRT_NO_SKIPS=1"
