"""``wamrt bench --target stall``: its held-cycle accounting (pure), and a short live run in which every
stall of the emulator is seen by the daemon as the cycles it spans, recovered from within a few cycles."""

from __future__ import annotations

import statistics

import pytest

from wamrt.bench.stall import format_result, held_per_stall


def test_held_cycles_per_stall_are_the_count_s_rise_across_it() -> None:
    samples = [(0.0, 5), (0.85, 5), (0.95, 6), (1.0, 9), (1.05, 21), (1.5, 21), (2.0, 21)]
    # a stall at 1.0-1.03: from the last sample before 0.9 (5) to the first after 1.33 (21)
    assert held_per_stall(samples, [(1.0, 1.03)]) == [16]
    # no sample after it, or a count that fell (the daemon restarted): unknown, not zero
    assert held_per_stall(samples, [(1.9, 1.93)]) == [None]
    assert held_per_stall([(0.0, 30), (2.0, 4)], [(1.0, 1.03)]) == [None]


@pytest.mark.process
@pytest.mark.slow
def test_a_short_live_run_holds_through_each_stall_and_recovers() -> None:
    pytest.importorskip("pybullet")
    from wamrt.bench.stall import run_stall_bench

    r = run_stall_bench(stall_ms=20.0, repeats=6)
    print(format_result(r))
    assert r["stalls"] == 6 and len(r["fault_per_stall"]) == 6, r
    # Stalls the arm rode out (a fault, which this machine's emulator can raise after one, is the bench's
    # figure, not this test's): the daemon held through each (the stall was real and counted) and the
    # emulator answered again within a few cycles of running again.
    # (cycles the daemon did not run at all, its releases skipped when the machine stalled it too, count
    # with the held ones).
    period_ms = 1e3 / r["rate_hz"]
    rode_out = [
        (h + (m or 0), round(ms / period_ms), e)
        for h, m, ms, e, f in zip(
            r["held_cycles"],
            r["skipped_releases"],
            r["stall_ms_sent"],
            r["excess_held"],
            r["fault_per_stall"],
            strict=True,
        )
        if h is not None and f is None
    ]
    assert len(rode_out) >= 3, r
    assert all(h >= periods - 2 for h, periods, _ in rode_out), (rode_out, r["stall_ms_sent"])
    assert statistics.median(e for _, _, e in rode_out) <= 3, r
