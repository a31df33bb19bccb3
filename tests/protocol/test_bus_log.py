"""The bus trace (``--bus-log``): python-can's own loggers, candump's ``.log`` format, a bounded drop-oldest
hand-off to a writer thread."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest

from wamrt.protocol import codec
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.bus_log import BusLog, host_lines, read_frames

PROJECT = Path(__file__).resolve().parents[2]


def test_frames_sent_and_received_are_written_in_candump_format(tmp_path: Path) -> None:
    path = tmp_path / "trace.log"
    log = BusLog(path, "can0", clock=iter((1.0, 2.25, 3.0)).__next__)  # stamps every frame (lock-step)
    log.sent(0x00A, codec.encode_get(5))
    log.received(0x546, codec.encode_reply(5, 2, wide=False), 99.0)
    log.sent(0x404, codec.encode_set(8, 0))
    log.close()
    lines = path.read_text().splitlines()
    assert len(lines) == 3
    assert lines == [
        "(1.000000) can0 00A#05 T",
        "(2.250000) can0 546#85000200 R",
        "(3.000000) can0 404#880000000000 T",
    ]
    msgs = list(read_frames(path))
    assert [(m.arbitration_id, bytes(m.data), m.is_rx) for m in msgs] == [
        (0x00A, b"\x05", False),
        (0x546, bytes.fromhex("85000200"), True),
        (0x404, bytes.fromhex("880000000000"), False),
    ]
    assert log.written == 3 and log.dropped == 0


def test_without_a_clock_sent_frames_get_the_wall_clock_and_received_ones_keep_theirs(tmp_path: Path) -> None:
    log = BusLog(tmp_path / "t.log")
    t0 = time.time()
    log.sent(0x001, b"\x05")
    log.received(0x426, bytes(4), t0 + 100.0)
    log.close()
    sent, received = read_frames(tmp_path / "t.log")
    assert t0 <= sent.timestamp <= time.time() and received.timestamp == pytest.approx(t0 + 100.0)


def test_the_oldest_frames_are_dropped_and_counted_when_the_writer_falls_behind(tmp_path: Path) -> None:
    log = BusLog(tmp_path / "t.log", maxlen=4, flush_s=60.0)  # the writer will not run before close
    for i in range(10):
        log.sent(i, bytes((i,)))
    assert log.dropped == 6
    log.close()
    assert log.dropped == 6 and log.written == 4
    assert [m.arbitration_id for m in read_frames(tmp_path / "t.log")] == [6, 7, 8, 9]


def test_frames_are_written_by_a_writer_process_that_outlives_a_ctrl_c(tmp_path: Path) -> None:
    """Formatting happens off the port's interpreter; SIGINT (Ctrl-C reaches the process group) does not
    stop the writer before it has written what it was given."""
    log = BusLog(tmp_path / "t.log")
    assert log._proc.pid != os.getpid()
    log.sent(0x001, b"\x05")
    log._proc.send_signal(signal.SIGINT)
    time.sleep(0.2)
    log.sent(0x002, b"\x05")
    log.close()
    assert [m.arbitration_id for m in read_frames(tmp_path / "t.log")] == [1, 2] and log.dropped == 0


def test_a_dead_writer_loses_frames_counted_and_never_raises(tmp_path: Path) -> None:
    log = BusLog(tmp_path / "t.log", flush_s=0.01)
    log._proc.kill()
    log._proc.wait(5)
    for i in range(3):
        log.sent(i, b"\x05")
    time.sleep(0.1)
    log.close()
    assert log.dropped == 3 and log.lost == 3


def test_a_port_traces_what_it_sends_and_receives(tmp_path: Path) -> None:
    a = FramePort(open_bus("virtual", "wamrt-bus-log"))
    b = FramePort(open_bus("virtual", "wamrt-bus-log"))
    log = BusLog(tmp_path / "a.log", "virtual", flush_s=0.01)
    a.bus_log = log
    try:
        assert a.send(0x001, b"\x05")
        assert b.recv(1.0) is not None
        assert b.send(0x426, bytes.fromhex("85000000"))
        assert a.recv(1.0) is not None
        log.flush()
        got = [(m.arbitration_id, m.is_rx, m.channel) for m in read_frames(tmp_path / "a.log")]
        assert got == [(0x001, False, "virtual"), (0x426, True, "virtual")]
    finally:
        log.close()
        a.close()
        b.close()


@pytest.mark.parametrize(
    ("name", "match"), [("trace.nope", "nope"), ("missing/trace.log", "no such directory")]
)
def test_a_bad_path_is_refused_clearly(tmp_path: Path, name: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        BusLog(tmp_path / name)


@pytest.mark.skipif(shutil.which("log2long") is None, reason="can-utils not installed (make sysdeps)")
def test_can_utils_read_the_trace(tmp_path: Path) -> None:
    path = tmp_path / "trace.log"
    log = BusLog(path, "can0")
    log.sent(0x001, codec.encode_set(5, 2))
    log.received(0x423, codec.encode_position(-2), 1.5)
    log.close()
    out = subprocess.run(["log2long"], stdin=path.open(), capture_output=True, text=True, check=True).stdout
    lines = out.splitlines()
    assert len(lines) == 2
    assert lines[0].split()[1:10] == ["can0", "001", "[6]", "85", "00", "02", "00", "00", "00"]
    assert lines[1].split()[1:7] == ["can0", "423", "[3]", "BF", "FF", "FE"]


def test_host_lines_list_the_host_frames_with_their_gaps() -> None:
    msgs = [
        can.Message(timestamp=10.0, arbitration_id=0x001, data=b"\x05", is_extended_id=False),
        can.Message(timestamp=10.0005, arbitration_id=0x426, data=bytes(4), is_extended_id=False),
        can.Message(timestamp=10.002, arbitration_id=0x002, data=b"\x05", is_extended_id=False),
    ]
    lines = host_lines(iter(msgs))
    assert [ln.split() for ln in lines] == [
        ["0.000", "0.000", "001", "[1]", "05"],
        ["2.000", "2.000", "002", "[1]", "05"],
    ]
    assert len(host_lines(iter(msgs), all_frames=True)) == 3
    assert host_lines(iter(msgs), times=False) == ["001 [1] 05", "002 [1] 05"]


def test_bus_log_command_prints_a_trace(tmp_path: Path) -> None:
    path = tmp_path / "t.log"
    log = BusLog(path)
    log.sent(0x00A, b"\x08")
    log.close()
    cmd = [sys.executable, "-m", "wamrt.protocol.bus_log", str(path)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=PROJECT, check=True).stdout
    assert out.split() == ["0.000", "0.000", "00A", "[1]", "08"]
    bare = subprocess.run(
        [*cmd, "--no-times"], capture_output=True, text=True, cwd=PROJECT, check=True
    ).stdout
    assert bare == "00A [1] 08\n"
    bad = subprocess.run([*cmd[:-1], str(tmp_path / "none.log")], capture_output=True, text=True, cwd=PROJECT)
    assert bad.returncode == 2 and "none.log" in bad.stderr


def test_daemon_and_emulator_refuse_a_bad_bus_log_path(tmp_path: Path) -> None:
    for command in ("daemon", "emulator"):
        r = subprocess.run(
            [sys.executable, "-m", "wamrt", command, "--bus-log", str(tmp_path / "no" / "x.log")],
            capture_output=True,
            text=True,
            cwd=PROJECT,
            timeout=60,
        )
        assert r.returncode == 2, r.stderr
        assert f"wamrt {command}: bus log" in r.stderr and "no such directory" in r.stderr
