"""The machine's floor in ``wamrt bench``: cyclictest's histogram read into percentiles and late wake-ups."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from wamrt.rt.bench import parse_cyclictest_histogram, run_cyclictest


def _histogram(buckets: dict[int, int], overflows: int, maximum: int) -> str:
    total = sum(buckets.values()) + overflows
    lines = ["# /dev/cpu_dma_latency set to 0us", "# Histogram"]
    lines += [f"{us:06d} {n:06d}" for us, n in sorted(buckets.items())]
    lines += [
        f"# Total: {total:09d}",
        "# Min Latencies: 00003",
        f"# Max Latencies: {maximum:05d}",
        f"# Histogram Overflows: {overflows:05d}",
        "# Histogram Overflow at cycle number:",
        "# Thread 0:",
    ]
    return "\n".join(lines) + "\n"


def test_percentiles_and_late_fraction_count_the_overflows() -> None:
    # 1000 samples: 980 at 10 us, 10 at 600 us, 5 at 1999 us, 5 beyond the histogram (a 12 ms stall).
    text = _histogram({10: 980, 600: 10, 1999: 5}, overflows=5, maximum=12000)
    out = parse_cyclictest_histogram(text, late_us=500.0)
    assert out is not None
    assert out["p50"] == 10.0 and out["max"] == 12000.0
    assert out["p99"] == 600.0  # the 990th sample
    assert out["late_fraction"] == pytest.approx(20 / 1000)
    # Beyond the buckets, a percentile is the maximum: 996th sample and up are 1999 us or overflows.
    heavy = parse_cyclictest_histogram(_histogram({10: 900}, overflows=100, maximum=5000))
    assert heavy is not None and heavy["p99"] == 5000.0 and "late_fraction" not in heavy


def test_an_empty_histogram_is_none() -> None:
    assert parse_cyclictest_histogram("# Histogram\n# Total: 000000000\n") is None


@pytest.mark.skipif(shutil.which("cyclictest") is None, reason="cyclictest (rt-tests) not installed")
@pytest.mark.skipif(os.geteuid() != 0, reason="cyclictest's SCHED_FIFO and mlockall need root")
def test_a_real_cyclictest_run_parses() -> None:
    proc = run_cyclictest(1.0, 1000, 0)
    assert proc is not None
    text, _ = proc.communicate(timeout=30)
    out = parse_cyclictest_histogram(text, late_us=500.0)
    assert out is not None, text[-500:]
    assert 0.0 <= out["p50"] <= out["p99"] <= out["max"]
    assert 0.0 <= out["late_fraction"] <= 1.0


@pytest.mark.skipif(os.geteuid() != 0, reason="mlockall needs root (or a memlock limit)")
def test_the_benchs_emulator_locks_its_memory() -> None:
    """The emulator given real-time settings (as ``wamrt bench`` starts it) is locked in memory like the
    daemon: unlocked, a machine's proactive reclaim (this VM's DAMON ``pageout`` scheme) can page out its
    code, and touching it again stalls the emulated pucks for tens of milliseconds."""
    from wamrt.protocol.bench import FakeArmProcess

    with FakeArmProcess("udp_multicast", module="sim_backend.node", extra_args=("--cpu", "1")) as emu:
        text = Path(f"/proc/{emu.proc.pid}/status").read_text()
    status = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    locked_kb = int(status["VmLck"].split()[0])
    assert locked_kb > 50_000, status["VmLck"]  # PyBullet, the interpreter and the world: all of it
