"""The shipped systemd units: they pass ``systemd-analyze verify`` (rendered with this checkout's venv in
place of the documented ``/opt/wamrt`` install path, since verify checks that ExecStart binaries exist),
the daemon carries the watchdog and restart settings and the permission (not the policy) for its loop
thread's SCHED_FIFO, every unit is sandboxed, and ``systemd-analyze security`` rates each within a
ceiling, the dashboard lowest."""

from __future__ import annotations

import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from wamrt.config import ProcessConfig
from wamrt.rt.realtime import HELPER_NICE

ROOT = Path(__file__).resolve().parents[2]
UNITS = ROOT / "systemd"
INSTALL_PREFIX = "/opt/wamrt/.venv/bin/wamrt"
NAMES = ("wamrt-vcan.service", "wamrt-daemon.service", "wamrt-emulator.service", "wamrt-dashboard.service")
LONG_RUNNING = ("wamrt-daemon.service", "wamrt-emulator.service", "wamrt-dashboard.service")

# Highest accepted `systemd-analyze security` exposure (0 best .. 10 worst) per unit. Measured with
# systemd 252: vcan 2.1 (root: loads a module, configures a link), daemon 1.5, emulator 1.5, dashboard
# 0.9; the unhardened units scored 9.2-9.6.
EXPOSURE_CEILING = {
    "wamrt-vcan.service": 2.2,
    "wamrt-daemon.service": 1.6,
    "wamrt-emulator.service": 1.6,
    "wamrt-dashboard.service": 1.0,
}

# Sandboxing every long-running unit has, as (directive, value).
COMMON_HARDENING = (
    ("NoNewPrivileges", "yes"),
    ("ProtectSystem", "strict"),
    ("ProtectHome", "yes"),
    ("PrivateTmp", "yes"),
    ("PrivateDevices", "yes"),
    ("PrivateUsers", "yes"),
    ("ProtectKernelTunables", "yes"),
    ("ProtectKernelModules", "yes"),
    ("ProtectKernelLogs", "yes"),
    ("ProtectControlGroups", "yes"),
    ("ProtectClock", "yes"),
    ("RestrictNamespaces", "yes"),
    ("RestrictSUIDSGID", "yes"),
    ("LockPersonality", "yes"),
    ("MemoryDenyWriteExecute", "yes"),
    ("SystemCallArchitectures", "native"),
    ("UMask", "0077"),
    ("CapabilityBoundingSet", ""),
)


def _directives(name: str) -> dict[str, list[str]]:
    """``[Service]`` of unit ``name``: every value of each directive, in order (a directive such as
    SystemCallFilter= may be given several times)."""
    out: dict[str, list[str]] = {}
    section = ""
    for raw in (UNITS / name).read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";")):
            continue
        if line.startswith("["):
            section = line.strip("[]")
            continue
        if section == "Service":
            key, _, value = line.partition("=")
            out.setdefault(key.strip(), []).append(value.strip())
    return out


def _one(d: dict[str, list[str]], key: str) -> str:
    assert key in d, f"{key}= missing"
    return d[key][-1]


def _target_wants() -> list[str]:
    for line in (UNITS / "wamrt.target").read_text().splitlines():
        if line.startswith("Wants="):
            return line.removeprefix("Wants=").split()
    return []


def _rendered(tmp_path: Path) -> Path:
    """The units with ExecStart pointing at this checkout's ``wamrt``."""
    wamrt_bin = Path(sys.executable).with_name("wamrt")
    if not wamrt_bin.exists():
        pytest.skip(f"no wamrt console script next to {sys.executable}")
    for f in UNITS.iterdir():
        if f.suffix in (".service", ".target"):
            (tmp_path / f.name).write_text(f.read_text().replace(INSTALL_PREFIX, str(wamrt_bin)))
    return tmp_path


def test_daemon_unit_has_watchdog_restart_and_realtime_permission() -> None:
    s = _directives("wamrt-daemon.service")
    assert _one(s, "Type") == "notify"
    assert _one(s, "WatchdogSec")
    assert _one(s, "Restart") == "on-failure"
    assert INSTALL_PREFIX in _one(s, "ExecStart")
    # The loop thread's own sched_setscheduler / mlockall are permitted by limits, without capabilities.
    assert int(_one(s, "LimitRTPRIO")) >= ProcessConfig().loop.priority
    assert _one(s, "LimitMEMLOCK") == "infinity"
    assert _one(s, "LimitRTTIME") == "infinity"
    assert "AmbientCapabilities" not in s
    # Every other thread starts at the helpers' nice value.
    assert int(_one(s, "Nice")) == HELPER_NICE
    assert set(NAMES) <= set(_target_wants())


@pytest.mark.parametrize("name", NAMES)
def test_no_unit_sets_a_process_wide_realtime_policy(name: str) -> None:
    s = _directives(name)
    for key in ("CPUSchedulingPolicy", "CPUSchedulingPriority", "CPUSchedulingResetOnFork"):
        assert key not in s, f"{name}: {key}= applies to every thread of the process"
    assert s.get("IOSchedulingClass", ["best-effort"])[-1] not in ("realtime", "1")


def test_emulator_runs_below_the_loop_within_its_limit() -> None:
    s = _directives("wamrt-emulator.service")
    argv = shlex.split(_one(s, "ExecStart"))
    priority = int(argv[argv.index("--priority") + 1])
    assert 0 < priority < ProcessConfig().loop.priority
    assert priority <= int(_one(s, "LimitRTPRIO"))
    assert _one(s, "LimitMEMLOCK") == "infinity"  # apply_realtime's mlockall


@pytest.mark.parametrize("name", LONG_RUNNING)
def test_long_running_units_are_sandboxed(name: str) -> None:
    s = _directives(name)
    for key, value in COMMON_HARDENING:
        assert _one(s, key) == value, f"{name}: {key}={value} expected"
    filters = s.get("SystemCallFilter", [])
    assert filters and filters[0] == "@system-service", f"{name}: SystemCallFilter=@system-service first"
    assert "~@privileged" in " ".join(filters[1:])
    assert _one(s, "SystemCallErrorNumber") == "EPERM"
    assert "2" in _one(s, "RestartPreventExitStatus").split()  # wamrt: bad configuration or arguments
    assert _one(s, "User") == _one(s, "Group") == "wamrt"


@pytest.mark.parametrize("name", ("wamrt-daemon.service", "wamrt-emulator.service"))
def test_bus_units_keep_can_multicast_and_the_shared_token(name: str) -> None:
    s = _directives(name)
    families = set(_one(s, "RestrictAddressFamilies").split())
    assert families == {"AF_UNIX", "AF_INET", "AF_INET6", "AF_CAN", "AF_NETLINK"}
    assert "IPAddressDeny" not in s  # udp_multicast sends to a group address, not to localhost
    assert _one(s, "StateDirectory") == "wamrt"  # /var/lib/wamrt: the token file both create
    assert "RestrictRealtime" not in s
    # sched_setscheduler / setpriority / sched_setaffinity live in @resources: not filtered out.
    assert "@resources" not in " ".join(s["SystemCallFilter"])


def test_daemon_can_reach_cpu_dma_latency_only() -> None:
    s = _directives("wamrt-daemon.service")
    assert _one(s, "BindPaths") == "-/dev/cpu_dma_latency"
    assert _one(s, "DeviceAllow") == "/dev/cpu_dma_latency rw"


def test_dashboard_is_the_strictest() -> None:
    s = _directives("wamrt-dashboard.service")
    assert set(_one(s, "RestrictAddressFamilies").split()) == {"AF_UNIX", "AF_INET", "AF_INET6"}
    assert _one(s, "IPAddressDeny") == "any" and _one(s, "IPAddressAllow") == "localhost"
    assert _one(s, "RestrictRealtime") == "yes"
    assert "@resources" in s["SystemCallFilter"][-1].split()
    assert "StateDirectory" not in s  # it only reads the token


def test_vcan_unit_keeps_only_what_it_needs() -> None:
    s = _directives("wamrt-vcan.service")
    assert set(_one(s, "CapabilityBoundingSet").split()) == {"CAP_SYS_MODULE", "CAP_NET_ADMIN"}
    assert set(_one(s, "RestrictAddressFamilies").split()) == {"AF_UNIX", "AF_NETLINK"}
    for key in ("NoNewPrivileges", "PrivateDevices", "PrivateTmp", "RestrictRealtime"):
        assert _one(s, key) == "yes"
    assert _one(s, "ProtectSystem") == "strict"


@pytest.mark.skipif(shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed")
@pytest.mark.parametrize("name", (*NAMES, "wamrt.target"))
def test_units_pass_systemd_analyze_verify(tmp_path: Path, name: str) -> None:
    rendered = _rendered(tmp_path)
    if name == "wamrt-vcan.service" and not Path("/sbin/modprobe").exists():
        pytest.skip("/sbin/modprobe missing (the kmod package): verify rejects the unit's ExecStart")
    proc = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", str(rendered / name)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=rendered,
    )
    ours = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "wamrt" in ln]
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert not ours, "\n".join(ours)


def _offline_security_supported() -> bool:
    if shutil.which("systemd-analyze") is None:
        return False
    help_text = subprocess.run(["systemd-analyze", "--help"], capture_output=True, text=True).stdout
    return "--offline" in help_text and "--threshold" in help_text


needs_offline_security = pytest.mark.skipif(
    not _offline_security_supported(), reason="systemd-analyze security --offline unavailable"
)


def _exposure(unit: Path, ceiling: float) -> tuple[float, int]:
    """(overall exposure level, exit status with ``--threshold`` at ``ceiling``)."""
    proc = subprocess.run(
        [
            "systemd-analyze",
            "security",
            "--offline=yes",
            f"--threshold={round(ceiling * 10)}",  # the threshold is on a 0..100 scale
            "--no-pager",
            str(unit),
        ],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=unit.parent,
    )
    m = re.search(r"Overall exposure level for \S+: (\d+(?:\.\d+)?)", proc.stdout)
    assert m, proc.stdout + proc.stderr
    return float(m.group(1)), proc.returncode


@needs_offline_security
def test_security_exposure_within_ceilings(tmp_path: Path) -> None:
    rendered = _rendered(tmp_path)
    scores = {}
    for name, ceiling in EXPOSURE_CEILING.items():
        score, rc = _exposure(rendered / name, ceiling)
        assert score <= ceiling and rc == 0, f"{name}: exposure {score} over {ceiling}"
        scores[name] = score
    dashboard = scores.pop("wamrt-dashboard.service")
    assert all(dashboard < v for v in scores.values()), f"dashboard {dashboard}, others {scores}"


@needs_offline_security
def test_security_threshold_rejects_an_unhardened_unit(tmp_path: Path) -> None:
    """The ceiling check can fail: the daemon unit stripped of its sandboxing scores over it."""
    rendered = _rendered(tmp_path)
    keep = ("Type", "ExecStart", "User", "Group", "Restart", "WatchdogSec", "NotifyAccess")
    lines = [
        ln
        for ln in (rendered / "wamrt-daemon.service").read_text().splitlines()
        if not ln or ln.startswith(("[", "#")) or ln.partition("=")[0] in keep or "=" not in ln
    ]
    bare = rendered / "wamrt-bare.service"
    bare.write_text("\n".join(lines) + "\n")
    score, rc = _exposure(bare, EXPOSURE_CEILING["wamrt-daemon.service"])
    assert score > EXPOSURE_CEILING["wamrt-daemon.service"] and rc != 0
