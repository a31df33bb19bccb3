"""When the host's next position request is due, learned from the requests themselves.

A WAM host polls at a fixed rate (GET P to group 4, then one packed torque frame per cycle). The real-time
emulator uses the prediction to keep its answering thread free when a request is due: no physics step and
no publication starts within ``GUARD_S`` before it, the thread polls the socket instead of sleeping from
``SPIN_S`` before it, and the deferred work runs in the cycle's quiet part, after its torque frame. A real
puck answers within microseconds because it does nothing else; this is how a Python process that also
steps physics and publishes can come close.

Pure logic on CLOCK_MONOTONIC seconds (no clock reads): :meth:`request`, :meth:`torques`, then ask
:meth:`quiet` and :meth:`spinning`.
"""

from __future__ import annotations

import math

GUARD_S = 350e-6
"""No deferred work starts this close before an expected request (s): a physics tick or a publication
takes 30-300 us in the live stack here (a cold cache)."""
SPIN_S = 150e-6
"""Poll for the request from this long before it is expected (s): a wake-up from ``select`` takes 30-60 us
on this machine's kernel, a poll a microsecond."""
MISS_S = 400e-6
"""A request this late (s) is not coming this cycle: stop waiting for it."""
MAX_DEFER_S = 1e-3
"""Deferred work never waits longer than this past its time (s), whatever the host does."""


class RequestSchedule:
    """The host's request period and phase, from the GET P arrival times."""

    def __init__(self) -> None:
        self.period: float | None = None
        """Estimated request period, s (None until two requests agreed)."""
        self.next_at = math.inf
        """When the next request is expected (inf: unknown)."""
        self.awaiting_torques = False
        """A request was answered and its cycle's torque frame has not come yet."""
        self._last = -math.inf
        self._mismatches = 0

    def request(self, t: float) -> None:
        """A GET P to the arm's group arrived at ``t``."""
        dt = t - self._last
        self._last = t
        p = self.period
        if p is None or not 0.8 * p < dt < 1.2 * p:
            self._mismatches += 1
            # a new rate (or the first requests): take the interval once it repeats
            if 0.0 < dt < 0.1 and (p is None or self._mismatches >= 3):
                self.period = dt
                self._mismatches = 0
        else:
            self.period = p + 0.05 * (dt - p)
            self._mismatches = 0
        self.next_at = t + self.period if self.period is not None else math.inf
        self.awaiting_torques = True

    def torques(self) -> None:
        """The cycle's torque frame arrived: its quiet part begins."""
        self.awaiting_torques = False

    def quiet(self, now: float) -> bool:
        """True when deferred work may start at ``now``: not within ``GUARD_S`` before the expected
        request (unless it is overdue by ``MISS_S``) and not between a request and its torque frame (for
        at most half a period)."""
        nxt = self.next_at
        if nxt - GUARD_S <= now <= nxt + MISS_S:
            return False
        p = self.period
        return not (self.awaiting_torques and p is not None and now < self._last + 0.5 * p)

    def spinning(self, now: float) -> bool:
        """True when the request is close enough (``SPIN_S`` before, up to ``MISS_S`` after) that the
        answering thread should poll rather than sleep."""
        return self.next_at - SPIN_S <= now <= self.next_at + MISS_S

    def quiet_from(self, now: float) -> float:
        """The first instant >= ``now`` at which :meth:`quiet` holds (an estimate: a frame may change it)."""
        if self.quiet(now):
            return now
        nxt = self.next_at
        if nxt - GUARD_S <= now <= nxt + MISS_S:
            return nxt + MISS_S
        return self._last + 0.5 * (self.period or 0.0)

    def spin_from(self) -> float:
        """When polling should begin (inf: no request expected)."""
        return self.next_at - SPIN_S
