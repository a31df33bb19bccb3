"""The fixed-rate release clock: absolute deadlines, skipped and counted overruns, and the work its final
spin does (a poll on every turn, one warm-up just before the release). Margins hold on a loaded machine;
``wamrt bench`` measures the timing itself."""

from __future__ import annotations

import itertools
import time

import pytest

from wamrt.rt.scheduler import FixedRateClock


class RecordingWork:
    def __init__(self) -> None:
        self.polls = 0
        self.warm_ns: list[int] = []
        self.turns: list[tuple[int, str]] = []
        """(time ns, "poll" | "warm") of every call."""

    def spin_poll(self) -> None:
        self.polls += 1
        self.turns.append((time.monotonic_ns(), "poll"))

    def warm_up(self) -> None:
        t = time.monotonic_ns()
        self.warm_ns.append(t)
        self.turns.append((t, "warm"))


def test_releases_are_on_an_absolute_grid_and_never_early() -> None:
    clock = FixedRateClock(500.0, spin_us=300.0)
    rels = [clock.wait() for _ in range(100)]
    period = clock.period_ns
    for a, b in itertools.pairwise(rels):
        assert b.release_ns - a.release_ns == period * (b.k - a.k)  # no drift, whatever the wake-ups
    assert all(r.wake_ns >= r.release_ns for r in rels)
    late = sorted(r.wake_ns - r.release_ns for r in rels)
    assert late[len(late) // 2] < 2_000_000  # median wake-up within 2 ms even on a loaded machine


def test_an_overrun_skips_the_releases_it_missed_and_counts_them() -> None:
    clock = FixedRateClock(100.0)
    first = clock.wait()
    time.sleep(0.045)  # a 45 ms cycle at 10 ms: the releases in between are gone
    late = clock.wait()
    assert late.missed >= 3 and clock.missed_total == late.missed
    assert late.k == first.k + 1 + late.missed
    assert (late.release_ns - first.release_ns) % clock.period_ns == 0
    assert late.wake_ns >= late.release_ns and late.release_ns > first.release_ns + 40_000_000


def test_the_spin_polls_and_warms_up_once_within_the_lead_before_each_release() -> None:
    """Each release: at most one warm-up, never before the lead, within its first half (a spin preempted
    past it skips the warm-up rather than delay the release: how many are warmed depends on the machine)."""
    lead_ns = 100_000
    clock = FixedRateClock(500.0, spin_us=400.0, warm_lead_us=lead_ns / 1000.0)
    work = RecordingWork()
    warmed = 0
    for _ in range(50):
        n0 = len(work.turns)
        rel = clock.wait(work)
        turns = work.turns[n0:]
        warm_at = rel.release_ns - lead_ns
        assert sum(1 for _, kind in turns if kind == "warm") <= 1  # at most once per release
        assert all(t >= warm_at for t, kind in turns if kind == "warm")  # never before the lead
        assert rel.wake_ns >= rel.release_ns
        # A warm-up comes in the lead's first half (the recorded time is taken inside the call, just after
        # the clock's reading; a late wake-up skips it instead).
        for t, kind in turns:
            if kind == "warm":
                warmed += 1
                assert t <= rel.release_ns - lead_ns // 2 + 50_000
    # on time, a release is warmed: nearly all of 50 on a quiet machine; a wake-up 350 us late (the spin
    # starts 400 us early) skips one, which this VM's stalls do now and then, not for half of them
    assert warmed >= 25, warmed
    assert work.polls > 50


def test_a_spin_that_starts_late_in_the_lead_skips_the_warm_up() -> None:
    """A sleep that overshoots into the second half of the lead leaves no time for a warm-up: skipped."""
    # The spin starts 200 us before the release, inside the second half of a 1000 us lead.
    clock = FixedRateClock(500.0, spin_us=200.0, warm_lead_us=1000.0)
    work = RecordingWork()
    for _ in range(20):
        clock.wait(work)
    assert work.warm_ns == []
    assert work.polls > 20  # it did spin


def test_without_spin_work_nothing_is_called_and_the_rate_is_validated() -> None:
    clock = FixedRateClock(1000.0)
    rel = clock.wait()
    assert rel.wake_ns >= rel.release_ns
    for bad in (0.0, -5.0, 20000.0):
        with pytest.raises(ValueError, match="rate_hz"):
            FixedRateClock(bad)
