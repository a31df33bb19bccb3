"""The shipped systemd units pass ``systemd-analyze verify`` (rendered with this checkout's venv in place of
the documented ``/opt/wamrt`` install path, since verify checks that ExecStart binaries exist), and the
daemon unit carries the real-time, watchdog and restart settings."""

from __future__ import annotations

import configparser
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
UNITS = ROOT / "systemd"
INSTALL_PREFIX = "/opt/wamrt/.venv/bin/wamrt"
NAMES = ("wamrt-vcan.service", "wamrt-daemon.service", "wamrt-emulator.service", "wamrt-dashboard.service")


def _unit(name: str) -> configparser.ConfigParser:
    cp = configparser.ConfigParser(strict=False, interpolation=None)
    cp.optionxform = str  # type: ignore[assignment,method-assign]
    cp.read_string((UNITS / name).read_text())
    return cp


def test_daemon_unit_has_realtime_watchdog_and_restart() -> None:
    s = _unit("wamrt-daemon.service")["Service"]
    assert s["Type"] == "notify"
    assert s["WatchdogSec"]
    assert s["Restart"] == "on-failure"
    assert s["CPUSchedulingPolicy"] == "fifo"
    assert 1 <= int(s["CPUSchedulingPriority"]) <= 99
    assert s["LimitRTPRIO"] and s["LimitMEMLOCK"] == "infinity"
    assert INSTALL_PREFIX in s["ExecStart"]
    target = _unit("wamrt.target")["Unit"]["Wants"].split()
    assert set(NAMES) <= set(target)


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
def test_units_pass_systemd_analyze_verify(tmp_path: Path) -> None:
    wamrt_bin = Path(sys.executable).with_name("wamrt")
    if not wamrt_bin.exists():
        pytest.skip(f"no wamrt console script next to {sys.executable}")
    for f in UNITS.iterdir():
        if f.suffix in (".service", ".target"):
            (tmp_path / f.name).write_text(f.read_text().replace(INSTALL_PREFIX, str(wamrt_bin)))
    files = [str(tmp_path / n) for n in (*NAMES, "wamrt.target")]
    proc = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", *files],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    ours = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "wamrt" in ln]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not ours, "\n".join(ours)
