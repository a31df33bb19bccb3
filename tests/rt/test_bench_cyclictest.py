"""The machine's floor in ``wamrt bench``: cyclictest's histogram read into percentiles and late wake-ups."""

from __future__ import annotations

import collections
import os
import re
import shutil
import time
from pathlib import Path

import pytest

from wamrt.bench.loop import (
    clusters,
    missed_release_events,
    misses_near,
    parse_cyclictest_histogram,
    parse_cyclictest_samples,
    run_cyclictest,
    stall_attribution,
)


def cyclictest_threads(text: str) -> list[int]:
    """The thread numbers that have ``-v`` sample lines in cyclictest's output."""
    return sorted({int(m.group(1)) for m in re.finditer(r"^\s*(\d+):\s*\d+:\s*\d+\s*$", text, re.MULTILINE)})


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


def test_a_histogram_of_one_thread_per_cpu_sums_the_threads() -> None:
    """``-S``: a count column per thread, a maximum per thread; the figures are the machine's (all CPUs)."""
    text = (
        "# Histogram\n000010 000990 000995\n000600 000010 000000\n"
        "# Max Latencies: 00700 07000\n# Histogram Overflows: 00000 00005\n"
    )
    out = parse_cyclictest_histogram(text, late_us=500.0)
    assert out is not None and out["max"] == 7000.0 and out["p50"] == 10.0
    assert out["late_fraction"] == pytest.approx(15 / 2000)
    lines = "0: 0: 12\n1: 0: 7000\n0: 1: 600\n1: 1: 9\n"
    assert cyclictest_threads(lines) == [0, 1]
    assert parse_cyclictest_samples(lines, 1) == [(0, 7000), (1, 9)]
    assert parse_cyclictest_samples(lines) == [(0, 12), (1, 600)]


def test_an_empty_histogram_is_none() -> None:
    assert parse_cyclictest_histogram("# Histogram\n# Total: 000000000\n") is None


@pytest.mark.skipif(shutil.which("cyclictest") is None, reason="cyclictest (rt-tests) not installed")
@pytest.mark.skipif(os.geteuid() != 0, reason="cyclictest's SCHED_FIFO and mlockall need root")
def test_a_real_cyclictest_run_parses() -> None:
    # 5 s at 200 us, read only at the end (as the bench does): more samples than cyclictest's 16384-sample
    # ring plus a pipe's worth, so a printer blocked on an unread pipe would print overwritten values.
    run = run_cyclictest(5.0, 200, 0)
    assert run is not None
    time.sleep(5.5)
    text = run.finish(timeout=30)
    out = parse_cyclictest_histogram(text, late_us=500.0)
    assert out is not None, text[-500:]
    assert 0.0 <= out["p50"] <= out["p99"] <= out["max"]
    assert 0.0 <= out["late_fraction"] <= 1.0
    # Every sample too (-v), in order, the largest being the histogram's maximum.
    samples = parse_cyclictest_samples(text)
    assert len(samples) > 16384
    assert [c for c, _ in samples] == list(range(len(samples)))
    assert max(us for _, us in samples) == out["max"]
    # The samples are the histogram's (the last few before exit may go unprinted): replayed values would
    # differ in most buckets.
    hist = {int(m[1]): int(m[2]) for m in re.finditer(r"^(\d+)\s+(\d+)", text, flags=re.MULTILINE)}
    from_samples = collections.Counter(min(us, 1999) for _, us in samples)
    diff = sum(abs(hist.get(k, 0) - from_samples.get(k, 0)) for k in set(hist) | set(from_samples))
    assert diff < 0.01 * sum(hist.values()), diff


def test_missed_releases_are_found_in_the_release_times_and_merged() -> None:
    p = 1_000_000  # 1 kHz
    rel = [k * p for k in range(10)] + [k * p for k in range(13, 20)] + [k * p for k in range(2500, 2502)]
    ev = missed_release_events(rel, p)
    assert ev == [(10 * p, 3), (20 * p, 2480)]
    assert missed_release_events([0, p, 2 * p], p) == []
    # Jitter of the release clock's rounding does not count as a miss.
    assert missed_release_events([0, p + 3, 2 * p - 2], p) == []
    # Merged while each event is within a second of the previous one.
    assert clusters([0, 5, 10**9 + 4, 10**9 + 6, 3 * 10**9], [1, 2, 3, 4, 5]) == [(0, 10), (3 * 10**9, 5)]
    assert clusters([0, 10**9], [1, 1]) == [(0, 1), (10**9, 1)]
    assert clusters([0, 5], [1, 2], gap_ns=4) == [(0, 1), (5, 2)]


def test_misses_are_attributed_to_cyclictest_stalls_within_the_window() -> None:
    s = 1_000_000_000
    events = [(10 * s, 30), (130 * s + 100_000_000, 40), (200 * s, 5)]
    late = [10 * s + 200_000_000, 130 * s]
    assert misses_near(events, late, 250_000_000) == 70
    assert misses_near(events, late, 50_000_000) == 0
    assert misses_near(events, [], 250_000_000) == 0


def test_stall_attribution_reads_the_samples_and_reports_clusters() -> None:
    # cyclictest at 1 kHz started at t0: samples 120000..120004 late (a stall at 120 s), one more at 300 s.
    t0 = 5 * 10**9
    lines = [f"       0: {c:8d}: {us:7d}" for c, us in ((0, 12), (120_000, 9000), (120_004, 700))]
    lines += ["       0:   120005:      20", "       0:   300000:     800", "000010 000003"]
    miss = [(t0 + 50 * 10**9, 1), (t0 + 120 * 10**9 + 3_000_000, 9)]
    out = stall_attribution(miss, "\n".join(lines) + "\n", t0, 1000.0)
    assert out["missed_at_s"] == [[50.0, 1], [120.003, 9]]
    assert out["cyclictest_late_at_s"] == [[120.0, 2, 9000], [300.0, 1, 800]]
    assert out["missed_with_cyclictest_late"] == 9
    bare = stall_attribution(miss, None, t0, 1000.0)
    assert bare["cyclictest_late_at_s"] is None and bare["missed_with_cyclictest_late"] is None


@pytest.mark.skipif(os.geteuid() != 0, reason="mlockall needs root (or a memlock limit)")
def test_the_benchs_emulator_locks_its_memory() -> None:
    """The emulator given real-time settings (as ``wamrt bench`` starts it) is locked in memory like the
    daemon: unlocked, a machine's proactive reclaim (this VM's DAMON ``pageout`` scheme) can page out its
    code, and touching it again stalls the emulated pucks for tens of milliseconds."""
    from wamrt.bench.bus import PYBULLET_EMULATOR, FakeArmProcess

    with FakeArmProcess("udp_multicast", module=PYBULLET_EMULATOR, extra_args=("--cpu", "1")) as emu:
        text = Path(f"/proc/{emu.proc.pid}/status").read_text()
    status = dict(line.split(":", 1) for line in text.splitlines() if ":" in line)
    locked_kb = int(status["VmLck"].split()[0])
    assert locked_kb > 50_000, status["VmLck"]  # PyBullet, the interpreter and the world: all of it


@pytest.mark.skipif(shutil.which("cyclictest") is None, reason="cyclictest (rt-tests) not installed")
@pytest.mark.skipif(os.geteuid() != 0, reason="cyclictest's SCHED_FIFO and mlockall need root")
def test_a_real_cyclictest_on_every_cpu_has_a_thread_per_cpu() -> None:
    run = run_cyclictest(2.0, 1000, -1, priority=99, every_cpu=True)
    assert run is not None
    time.sleep(2.5)
    text = run.finish(timeout=30)
    threads = cyclictest_threads(text)
    assert threads == list(range(len(os.sched_getaffinity(0))))
    # every thread at the one interval: 2 s at 1 ms each, the last few unprinted at exit. A wake-up L us
    # late skips the L // 1000 periods it overran (cyclictest moves its next release past the present), so
    # a stalled machine prints fewer samples but the periods they cover still add up to the run.
    for k in threads:
        samples = parse_cyclictest_samples(text, k)
        assert len(samples) <= 2001
        assert 1900 <= sum(1 + us // 1000 for _, us in samples) <= 2001 + 10
    out = parse_cyclictest_histogram(text)
    assert out is not None and out["max"] == max(
        us for k in threads for _, us in parse_cyclictest_samples(text, k)
    )
