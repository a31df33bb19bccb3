"""``wamrt demo``: three processes up, the arm active, the URL printed; SIGTERM / SIGINT stop everything
within 2 s; bad arguments exit 2 with a one-line reason."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from fake_system import free_port

pytestmark = pytest.mark.timeout(180)


def _children(pid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                stat = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(stat[1]) == pid:
                out.append(int(d.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_demo_comes_up_and_stops_within_2_s(tmp_path: Path, sig: signal.Signals) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{free_port()}"]\n[auth]\ntoken_file = "{tmp_path / "token"}"\n'
    )
    port = free_port()
    p = subprocess.Popen(
        [sys.executable, "-m", "wamrt", "demo", "--port", str(port), "--config", str(cfg)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, PYTHONUNBUFFERED="1"),
    )
    assert p.stdout is not None
    lines = []
    try:
        t_end = time.monotonic() + 120
        for line in p.stdout:
            lines.append(line)
            if line.startswith("dashboard:") or time.monotonic() > t_end:
                break
        text = "".join(lines)
        assert f"dashboard: http://127.0.0.1:{port}" in text, text
        assert "arm active" in text, text
        with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=10) as r:
            assert r.status == 200
        kids = _children(p.pid)
        assert len(kids) == 3, kids
        t0 = time.monotonic()
        p.send_signal(sig)
        rc = p.wait(10)
        took = time.monotonic() - t0
        assert rc == 0
        assert took < 2.0, f"stop took {took:.2f} s"
        time.sleep(0.2)
        assert not [k for k in kids if _alive(k)], "children left running"
    finally:
        if p.poll() is None:
            p.kill()
            p.wait(5)


def test_demo_does_not_offer_the_in_process_bus(tmp_path: Path) -> None:
    """python-can's virtual bus lives inside one process and the demo runs three: not a ``--bus`` choice,
    and a configuration naming it is refused with that reason."""
    r = subprocess.run(
        [sys.executable, "-m", "wamrt", "demo", "--bus", "virtual"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert "invalid choice: 'virtual' (choose from 'auto', 'socketcan', 'udp_multicast')" in r.stderr
    f = tmp_path / "c.toml"
    f.write_text('[bus]\ninterface = "virtual"\n')
    cmd = [sys.executable, "-m", "wamrt", "demo", "--config", str(f)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert "the virtual bus lives inside one process" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_demo_rejects_a_bad_port() -> None:
    r = subprocess.run(
        [sys.executable, "-m", "wamrt", "demo", "--port", "0"], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2


@pytest.mark.parametrize(
    "args",
    [
        ["--target", "loop", "--segment", "0"],
        ["--target", "loop", "--duration", "-5"],
        ["--target", "loop", "--segment", "nan"],
        ["--loop-duration", "inf"],
        ["--target", "loop", "--browser-cpus", "some"],
        ["--target", "bogus"],
    ],
)
def test_dashboard_bench_rejects_bad_arguments_before_starting_anything(args: list[str]) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "wamrt", "dashboard-bench", *args], capture_output=True, text=True, timeout=60
    )
    assert r.returncode == 2
    assert "dashboard-bench" in r.stderr and "error" in r.stderr
