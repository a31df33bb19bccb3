"""The command line: help, config, token, bad input, exit codes."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest

from wamrt.cli import main
from wamrt.ports import free_tcp_port


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "wamrt", *args], capture_output=True, text=True, timeout=120, env=env
    )


def test_help_lists_the_commands():
    r = run("--help")
    assert r.returncode == 0
    for cmd in ("config", "token", "bench"):
        assert cmd in r.stdout


def test_config_prints_parseable_defaults(capsys):
    assert main(["config"]) == 0
    table = tomllib.loads(capsys.readouterr().out)
    assert table["loop"]["rate_hz"] == 500.0
    assert table["zenoh"]["listen"] == ["tcp/127.0.0.1:7447"]
    assert table["zenoh"]["multicast_scouting"] is False
    assert table["telemetry"]["rate_hz"] == 100.0


def test_bad_config_key_exits_2_with_the_key(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[loop]\nrate_hz = 500\nrate = 3\n")
    assert main(["config", "--config", str(f)]) == 2
    err = capsys.readouterr().err
    assert "loop.rate" in err and len(err.strip().splitlines()) == 1


def test_out_of_range_rate_is_rejected(tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text("[loop]\nrate_hz = 5000\n")
    assert main(["config", "--config", str(f)]) == 2
    assert "rate_hz" in capsys.readouterr().err


def test_token_is_created_private_and_stable(tmp_path):
    f = tmp_path / "c.toml"
    tok_file = tmp_path / "sub" / "token"
    f.write_text(f'[auth]\ntoken_file = "{tok_file}"\n')
    a = run("token", "--config", str(f))
    b = run("token", "--config", str(f))
    assert a.returncode == 0 and a.stdout == b.stdout and len(a.stdout.strip()) == 64
    assert stat.S_IMODE(os.stat(tok_file).st_mode) == 0o600


def test_bad_bench_argument_is_rejected():
    r = run("bench", "--rate", "nan")
    assert r.returncode == 2 and "rate" in r.stderr


def test_bench_rejects_a_bad_configuration_before_starting_anything(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[loop]\nwarm_up = 'yes'\n")
    r = run("bench", "--duration", "1", "--config", str(f))
    assert r.returncode != 0 and "loop.warm_up" in r.stderr


def test_bench_out_stores_the_result_with_its_provenance(tmp_path):
    import json

    out = tmp_path / "bench" / "emulator.json"
    r = run("bench", "--target", "emulator", "--duration", "0.2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    stored = json.loads(out.read_text())
    prov = stored.pop("provenance")
    assert prov["commit"] and prov["date"] and "--out" in prov["command"] and prov["machine"]["cpus"] >= 1
    assert stored and all(key in r.stdout for key in stored)  # what it printed, less the provenance
    # a directory is refused before anything runs, and nothing is written into it
    r = run("bench", "--target", "emulator", "--duration", "0.2", "--out", str(tmp_path))
    assert r.returncode == 2 and "a directory; name the JSON file" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bench"]


def test_bad_experiment_and_train_counts_are_rejected():
    r = run("experiment", "--compare", "--ensemble", "0")
    assert r.returncode == 2 and "--ensemble" in r.stderr and "must be >= 1" in r.stderr
    r = run("train", "--epochs", "-5")
    assert r.returncode == 2 and "--epochs" in r.stderr
    r = run("train", "--lr", "nan")
    assert r.returncode == 2 and "--lr" in r.stderr
    r = run("train", "--hidden", "0")
    assert r.returncode == 2 and "--hidden" in r.stderr


def test_a_bad_failover_repeat_count_is_rejected_before_starting_anything():
    r = run("bench", "--target", "failover", "--repeats", "0")
    assert r.returncode == 2 and "--repeats" in r.stderr and "must be >= 1" in r.stderr


def test_a_bad_stall_length_is_rejected_before_starting_anything():
    for bad in ("0", "-5", "nan", "5000"):
        r = run("bench", "--target", "stall", "--stall-ms", bad)
        assert r.returncode == 2 and "--stall-ms" in r.stderr, (bad, r.stderr)


def test_the_emulator_has_one_entry_point_with_the_same_options():
    """``wamrt emulator`` and ``python -m sim_backend`` are one parser (sim_backend.cli); a bad option or
    configuration exits 2 with a reason before any bus is opened."""
    ours = run("emulator", "--help")
    theirs = subprocess.run(
        [sys.executable, "-m", "sim_backend", "--help"], capture_output=True, text=True, timeout=120
    )
    assert ours.returncode == 0 and theirs.returncode == 0
    options = ("--config", "--scenario", "--bus-log", "--bus", "--bus-port", "--drop", "--stdin")
    for option in options:
        assert option in ours.stdout and option in theirs.stdout
    bad = subprocess.run(
        [sys.executable, "-m", "sim_backend", "--drop", "1.5"], capture_output=True, text=True, timeout=120
    )
    assert bad.returncode == 2 and "--drop" in bad.stderr


def test_version_is_the_installed_distribution_s() -> None:
    r = run("--version")
    assert r.returncode == 0 and r.stdout == f"wamrt {version('wamrt')}\n"


def test_the_daemon_refuses_a_bad_file_with_config_check_s_lines(tmp_path: Path) -> None:
    """``wamrt daemon`` reads the file through the same validator: the same problems, naming the file."""
    f = tmp_path / "bad.toml"
    f.write_text('[daemon]\ncontroller = "smcc"\n[controller.smc]\nK_g = -1\n[observer.hosm]\nLx = 1\n')
    check = run("config", "--check", str(f))
    daemon = run("daemon", "--config", str(f))
    assert check.returncode == daemon.returncode == 2
    lines = check.stderr.splitlines()
    assert len(lines) == 3 and all(line.startswith(f"wamrt config: {f}: ") for line in lines)
    assert daemon.stderr.splitlines() == [line.replace("wamrt config:", "wamrt daemon:", 1) for line in lines]
    emulator = run("emulator", "--config", str(f), "--stdin")
    assert emulator.returncode == 2 and "controller.smc.K_g" in emulator.stderr


@pytest.mark.parametrize("command", ["daemon", "emulator"])
def test_a_missing_can_device_is_one_line_and_exit_1(command: str) -> None:
    stdin = ["--stdin"] if command == "emulator" else []
    r = run(command, "--bus", "socketcan", "--channel", "wamrtnone0", *stdin)
    assert r.returncode == 1, r.stderr
    (line,) = [ln for ln in r.stderr.splitlines() if not ln.startswith("pybullet build time")]
    assert line.startswith(f"wamrt {command}: ") and "socketcan wamrtnone0" in line
    assert "Traceback" not in r.stderr


def test_renamed_options_are_refused_with_their_new_names() -> None:
    r = run("emulator", "--interface", "udp_multicast")
    assert r.returncode == 2 and "--interface udp_multicast: this option is now --bus" in r.stderr
    r = run("emulator", "--port", "43113")
    assert r.returncode == 2 and "this option is now --bus-port" in r.stderr
    r = run("experiment", "--bus", "virtual")
    assert r.returncode == 2 and "this option is now --plant inprocess|bus" in r.stderr


def test_log_level_sets_the_threshold(tmp_path: Path) -> None:
    """``--log-level`` on a command: its own INFO lines appear at info and not at warning."""
    f = tmp_path / "c.toml"
    f.write_text(f'[bus]\ninterface = "virtual"\n[zenoh]\nlisten = ["tcp/127.0.0.1:{free_tcp_port()}"]\n')
    env = {**os.environ, "WAMRT_PURE": "1"}
    info = _run_briefly(["emulator", "--config", str(f), "--log-level", "info"], env)
    warning = _run_briefly(["emulator", "--config", str(f), "--log-level", "warning"], env)
    assert "INFO emulated WAM on bus virtual" in info
    assert "INFO" not in warning
    bad = run("emulator", "--log-level", "loud")
    assert bad.returncode == 2 and "--log-level" in bad.stderr


def _run_briefly(args: list[str], env: dict[str, str], seconds: float = 8.0) -> str:
    """stderr of ``wamrt ARGS`` stopped by SIGTERM after it logged its start (or after ``seconds``)."""
    import signal
    import time

    p = subprocess.Popen(
        [sys.executable, "-m", "wamrt", *args], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, env=env
    )
    time.sleep(seconds)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=30)
    return err.decode()
