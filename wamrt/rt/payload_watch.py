"""The payload watch: a force estimate that persists where no contact is expected is a model error, most
often a tool put on or taken off since the gravity calibration (``wamrt calibrate``). The daemon flags it
in its state (``payload_change_n``) and the dashboard names it; nothing fights it.

Where no contact is expected: while the task's joint-space moves drive the arm (approach, return, an
operator's pose: ``Task.move``). A tool of mass m the model does not know appears there as a force of
about -m g along z (world frame); the watch flags |f_z| above ``THRESHOLD_N`` held for ``HOLD_S`` and clears
the flag after as long below it (both within such moves).
"""

from __future__ import annotations

import math

THRESHOLD_N = 3.0
"""Along z, N: a 0.3 kg tool (the free-space estimate of a calibrated arm stays within about 1 N)."""
HOLD_S = 1.0
"""How long the force must persist, s (a move's acceleration transients last less)."""


class PayloadWatch:
    """Flags a persistent free-space force along z; ``update`` every active cycle."""

    def __init__(self, threshold_n: float = THRESHOLD_N, hold_s: float = HOLD_S) -> None:
        self.threshold_n = threshold_n
        self.hold_s = hold_s
        self.change_n = math.nan
        """The mean f_z over the window that raised the flag, N; NaN: no flag."""
        self._since = -1.0
        self._sum = 0.0
        self._n = 0
        self._quiet_since = -1.0

    def reset(self) -> None:
        """The window restarts (a new activation); a raised flag stays until quiet moves clear it."""
        self._since = -1.0
        self._quiet_since = -1.0

    def update(self, t: float, f_z: float, free: bool) -> None:
        """The force estimate along z (N) at t (s); ``free``: no contact is expected this cycle."""
        if not free:
            self._since = -1.0
            self._quiet_since = -1.0
            return
        if abs(f_z) > self.threshold_n:
            self._quiet_since = -1.0
            if self._since < 0.0:
                self._since, self._sum, self._n = t, 0.0, 0
            self._sum += f_z
            self._n += 1
            if t - self._since >= self.hold_s:
                self.change_n = self._sum / self._n
            return
        self._since = -1.0
        if not math.isnan(self.change_n):
            if self._quiet_since < 0.0:
                self._quiet_since = t
            elif t - self._quiet_since >= self.hold_s:
                self.change_n = math.nan
                self._quiet_since = -1.0
