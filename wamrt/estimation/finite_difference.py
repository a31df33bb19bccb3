"""libbarrett's velocity baseline: backward finite difference of the joint angles followed by a first-order
low-pass filter at 180 rad/s, discretised with the bilinear (Tustin) transform, no prewarping:

    v_k = (q_k - q_(k-1)) / h
    y_k = (w h (v_k + v_(k-1)) + (2 - w h) y_(k-1)) / (2 + w h),   w = 180 rad/s

It estimates no force (``f_ext_hat`` and ``tau_ext_hat`` are zero).
"""

from __future__ import annotations

from wamrt.estimation.base import ObserverOutput
from wamrt.estimation.neutral import NeutralMembers
from wamrt.estimation.settings import FdSettings
from wamrt.model.linalg2 import Vec2

ZERO: Vec2 = (0.0, 0.0)


class TustinLowPass:
    """First-order low-pass w / (s + w), Tustin-discretised, per scalar channel pair (2 joints)."""

    __slots__ = ("_a", "_b", "_h", "u", "w", "y")

    def __init__(self, w: float) -> None:
        self.w = w
        self._h = -1.0
        self._a = self._b = 0.0
        self.u: Vec2 = ZERO
        self.y: Vec2 = ZERO

    def reset(self, value: Vec2) -> None:
        """Steady state at ``value``."""
        self.u = value
        self.y = value

    def update(self, u: Vec2, h: float) -> Vec2:
        if h != self._h:
            wh = self.w * h
            self._a = wh / (2.0 + wh)
            self._b = (2.0 - wh) / (2.0 + wh)
            self._h = h
        a, b, up, yp = self._a, self._b, self.u, self.y
        y = (a * (u[0] + up[0]) + b * yp[0], a * (u[1] + up[1]) + b * yp[1])
        self.u = u
        self.y = y
        return y


class FiniteDifferenceObserver(NeutralMembers):
    """Finite difference + 180 rad/s low-pass velocity (implements ``Observer``; no force estimate)."""

    name = "fd"

    def __init__(self, settings: FdSettings | None = None) -> None:
        s = settings or FdSettings()
        self.settings = s
        self.filter = TustinLowPass(s.cutoff)
        self._q: Vec2 = ZERO
        self._out = ObserverOutput(ZERO, ZERO, ZERO, ZERO)

    def reset(self, q: Vec2, qd: Vec2 = ZERO) -> None:
        self._q = q
        self.filter.reset(qd)
        self._out = ObserverOutput(qd, ZERO, ZERO, q)

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = ZERO) -> ObserverOutput:
        """q_meas in rad, dt in s; tau and dtau are ignored."""
        q = self._q
        v = ((q_meas[0] - q[0]) / dt, (q_meas[1] - q[1]) / dt)
        self._q = q_meas
        self._out = ObserverOutput(self.filter.update(v, dt), ZERO, ZERO, q_meas)
        return self._out

    @property
    def output(self) -> ObserverOutput:
        return self._out

    def gains(self) -> dict[str, list[float]]:
        return {"cutoff": [self.settings.cutoff]}
