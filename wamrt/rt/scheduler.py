"""A fixed-rate release clock with absolute deadlines: sleep until shortly before the release, then spin.

Releases are at ``t0 + k * period`` (no drift). When a cycle overruns past one or more releases, those
releases are skipped (not run late back-to-back) and counted in ``missed``.
"""

from __future__ import annotations

import time
from typing import NamedTuple, Protocol


class Release(NamedTuple):
    k: int
    """Release index since start."""
    release_ns: int
    """The scheduled release time (time.monotonic_ns clock)."""
    wake_ns: int
    """When the wait actually returned."""
    missed: int
    """Releases skipped before this one (0 normally)."""


class SpinWork(Protocol):
    """What the final spin before a release may do besides reading the clock (each call a few us at most)."""

    def spin_poll(self) -> None:
        """Called on every turn of the spin."""

    def warm_up(self) -> None:
        """Called once, ``warm_lead_us`` before the release (skipped when the spin reaches that point only
        in the second half of the lead)."""


class FixedRateClock:
    """Absolute-deadline periodic releases. ``spin_us``: busy-wait margin before each release, us;
    ``warm_lead_us``: how long before the release :meth:`wait` calls ``SpinWork.warm_up``, us."""

    def __init__(self, rate_hz: float, spin_us: float = 200.0, warm_lead_us: float = 40.0) -> None:
        if not (0.0 < rate_hz <= 10000.0):
            raise ValueError(f"rate_hz must be within (0, 10000], got {rate_hz}")
        self.period_ns = round(1e9 / rate_hz)
        self.spin_ns = max(0, round(spin_us * 1000.0))
        self.warm_lead_ns = max(0, round(warm_lead_us * 1000.0))
        self._k = 0
        self._t0 = time.monotonic_ns()
        self.missed_total = 0

    def restart(self) -> None:
        self._k = 0
        self._t0 = time.monotonic_ns()

    def wait(self, work: SpinWork | None = None) -> Release:
        """Block until the next release and return its timing; ``work``: see :class:`SpinWork`."""
        self._k += 1
        target = self._t0 + self._k * self.period_ns
        now = time.monotonic_ns()
        missed = 0
        if now > target + self.period_ns // 2:
            # Overran past the release: skip to the next one still ahead.
            missed = (now - target) // self.period_ns + 1
            self._k += missed
            target += missed * self.period_ns
            self.missed_total += missed
        remaining = target - now
        if remaining > self.spin_ns:
            time.sleep((remaining - self.spin_ns) / 1e9)
        if work is None:
            while True:
                now = time.monotonic_ns()
                if now >= target:
                    break
        else:
            warm_at = target - self.warm_lead_ns
            # A warm-up is a system call of up to ~15 us: one that could not start in the first half of the
            # lead (a late wake-up from the sleep) is skipped rather than allowed to delay the release.
            warm_by = target - self.warm_lead_ns // 2
            warmed = False
            while True:
                now = time.monotonic_ns()
                if now >= target:
                    break
                if not warmed and now >= warm_at:
                    warmed = True
                    if now <= warm_by:
                        work.warm_up()
                        continue
                work.spin_poll()
        return Release(self._k, target, now, int(missed))
