"""Gain adaptation for the second-order sliding-mode observer / differentiator, per scalar channel.

Every adapter maps the channel's errors (e = q - x1hat in rad, s1 = x1hat' - x2hat in rad/s) to the three
injection gains (g0, g1, g2) of ``differentiators`` (on |e|^(2/3), |e|^(1/3), sign e).

- ``paper``: Eqs. (12)-(14) of the paper, faithfully, on the paper's recursive gains
  lam2' = gamma |s2|^(5/3) (s2 = e), lam1' = gamma |s1|^(3/2), lam0' = gamma s1 * integral(sign s1) dt,
  mapped to the non-recursive gains as (g0, g1, g2) = (lam2, lam1 sqrt(lam2), lam0) (exact when k2 = 0).
  lam2 and lam1 can only grow; lam0 can change sign (``nonnegative`` clips it at 0 if asked).
- ``bounded`` (default): one common Levant constant L_hat, gains = levant_gains(L_hat) so the Levant ratios
  always hold. In log space, ln L_hat' = gamma * min(|e| / mu - 1, max_excess) while |e| > mu (dead zone mu
  sized to the encoder quantum), minus a leakage ``leakage * ln(L_hat / L0)`` toward the nominal L0; then
  projection onto [floor * L0, ceiling * L0].
- ``none``: constant nominal gains.
"""

from __future__ import annotations

import math
from typing import Protocol

from wamrt.estimation.differentiators import LEVANT_RATIOS, State3, levant_gains
from wamrt.estimation.settings import AdaptationSettings


class GainAdapter(Protocol):
    """Adaptive gains of one channel."""

    def reset(self) -> None:
        """Back to the nominal gains."""

    def update(self, e: float, s1: float, h: float) -> State3:
        """Advance by h (s) with the channel's errors; returns (g0, g1, g2)."""
        ...

    def gains(self) -> State3:
        """Current (g0, g1, g2)."""
        ...

    def scale(self) -> float:
        """The adapted Levant constant L_hat (or its equivalent), in the channel's units / s^3."""
        ...


class ConstantGains:
    """No adaptation: the nominal Levant gains for L0."""

    __slots__ = ("L0", "_g")

    def __init__(self, L0: float, ratios: State3 = LEVANT_RATIOS) -> None:
        self.L0 = L0
        self._g = levant_gains(L0, ratios)

    def reset(self) -> None:
        pass

    def update(self, e: float, s1: float, h: float) -> State3:
        return self._g

    def gains(self) -> State3:
        return self._g

    def scale(self) -> float:
        return self.L0


class PaperAdaptation:
    """The paper's Eqs. (12)-(14), integrated by forward Euler, started from the nominal gains for L0."""

    __slots__ = ("L0", "_init", "gamma", "integral_sign", "lam0", "lam1", "lam2", "nonnegative", "ratios")

    def __init__(
        self, L0: float, gamma: float = 1.0, nonnegative: bool = False, ratios: State3 = LEVANT_RATIOS
    ) -> None:
        self.L0 = L0
        self.gamma = gamma
        self.nonnegative = nonnegative
        self.ratios = ratios
        g0, g1, g2 = levant_gains(L0, ratios)
        self._init = (g0, g1 / math.sqrt(g0), g2)
        self.lam2, self.lam1, self.lam0 = self._init
        self.integral_sign = 0.0

    def reset(self) -> None:
        self.lam2, self.lam1, self.lam0 = self._init
        self.integral_sign = 0.0

    def update(self, e: float, s1: float, h: float) -> State3:
        k = h * self.gamma
        a = abs(e)
        if a > 0.0:
            self.lam2 += k * a * math.cbrt(a * a)  # |e|^(5/3)
        b = abs(s1)
        if b > 0.0:
            self.lam1 += k * b * math.sqrt(b)  # |s1|^(3/2)
            self.integral_sign += h if s1 > 0.0 else -h
        self.lam0 += k * s1 * self.integral_sign
        if self.nonnegative and self.lam0 < 0.0:
            self.lam0 = 0.0
        return self.gains()

    def gains(self) -> State3:
        return (self.lam2, self.lam1 * math.sqrt(self.lam2), self.lam0)

    def scale(self) -> float:
        """The L for which lam0 would be Levant's 1.1 L."""
        return self.lam0 / self.ratios[2]


class BoundedAdaptation:
    """One common Levant constant L_hat with dead zone, leakage toward L0 and projection (module doc)."""

    __slots__ = ("L", "L0", "_g", "_g0", "gamma", "hi", "leakage", "lo", "max_excess", "mu", "ratios")

    def __init__(
        self,
        L0: float,
        dead_zone: float,
        gamma: float = 2.0,
        leakage: float = 2.0,
        floor: float = 0.5,
        ceiling: float = 20.0,
        max_excess: float = 10.0,
        ratios: State3 = LEVANT_RATIOS,
    ) -> None:
        if not (L0 > 0.0 and dead_zone > 0.0 and 0.0 < floor <= 1.0 <= ceiling):
            raise ValueError("need L0 > 0, dead_zone > 0, 0 < floor <= 1 <= ceiling")
        self.L0 = L0
        self.mu = dead_zone
        self.gamma = gamma
        self.leakage = leakage
        self.lo = floor * L0
        self.hi = ceiling * L0
        self.max_excess = max_excess
        self.ratios = ratios
        self._g0 = levant_gains(L0, ratios)
        self.L = L0
        self._g = self._g0

    def reset(self) -> None:
        self.L = self.L0
        self._g = self._g0

    def update(self, e: float, s1: float, h: float) -> State3:
        a = abs(e)
        if a <= self.mu and self.L == self.L0:
            return self._g
        rate = 0.0
        if a > self.mu:
            x = a / self.mu - 1.0
            rate = self.gamma * (x if x < self.max_excess else self.max_excess)
        ln = math.log(self.L / self.L0)
        rate -= self.leakage * ln
        if rate == 0.0:
            return self._g
        L = self.L * math.exp(h * rate)
        if L < self.lo:
            L = self.lo
        elif L > self.hi:
            L = self.hi
        if a <= self.mu and abs(math.log(L / self.L0)) < 1e-9:
            L = self.L0
        self.L = L
        self._g = levant_gains(L, self.ratios) if L != self.L0 else self._g0
        return self._g

    def gains(self) -> State3:
        return self._g

    def scale(self) -> float:
        return self.L

    def bounds(self) -> tuple[State3, State3]:
        """Lowest and highest (g0, g1, g2) the projection allows."""
        return (levant_gains(self.lo, self.ratios), levant_gains(self.hi, self.ratios))


def make_adapter(settings: AdaptationSettings, L0: float, joint: int) -> GainAdapter:
    """The adapter of joint ``joint`` (0 or 1) for nominal Levant constant L0 (rad/s^3)."""
    if settings.law == "bounded":
        return BoundedAdaptation(
            L0,
            settings.dead_zone[joint],
            settings.gamma,
            settings.leakage,
            settings.floor,
            settings.ceiling,
            settings.max_excess,
        )
    if settings.law == "paper":
        return PaperAdaptation(L0, settings.paper_gamma, settings.nonnegative)
    if settings.law == "none":
        return ConstantGains(L0)
    raise ValueError(f"adaptation.law: unknown law {settings.law!r}")
