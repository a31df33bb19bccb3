"""The observers' settings types (the ``[observer]`` table, see ``wamrt.estimation.factory``), read by
:func:`wamrt.settings.load`.

Interpreted, not compiled (``wamrt.native``): mypyc would strip the annotations msgspec reads. The compiled
observer copies the numbers it uses every cycle into its own attributes at construction.
"""

from __future__ import annotations

from typing import Literal

import msgspec

from wamrt.estimation.differentiators import LEVANT_RATIOS, SCHEMES, Scheme
from wamrt.settings import ConfigError, Settings

AdaptationLaw = Literal["bounded", "paper", "none"]
FrictionLaw = Literal["implicit", "smooth"]
VelocitySource = Literal["fd", "hosm"]


class AdaptationSettings(Settings, frozen=True):
    """Settings of the gain adaptation (TOML table ``[observer.adaptation]``)."""

    law: AdaptationLaw = "bounded"
    dead_zone: tuple[float, float] = (1.1e-4, 3.4e-4)
    """Bounded law: |e| (rad) below which the gains do not grow, per joint; 4 encoder quanta of the planar
    WAM (2.7e-5 rad on q1, 8.5e-5 rad on q2, motor-space 4096 counts/rev)."""
    gamma: float = 2.0
    """Bounded law: growth rate of ln L_hat per unit of normalised excess |e|/mu - 1, 1/s."""
    max_excess: float = 10.0
    """Bounded law: cap on the normalised excess (limits the growth rate to gamma * max_excess)."""
    leakage: float = 2.0
    """Bounded law: leakage rate of ln L_hat toward ln L0, 1/s."""
    floor: float = 0.5
    """Bounded law: lower bound of L_hat as a multiple of the nominal L0."""
    ceiling: float = 20.0
    """Bounded law: upper bound of L_hat as a multiple of the nominal L0."""
    paper_gamma: float = 1.0
    """Paper law: rate multiplier of Eqs. (12)-(14) (1 = as printed)."""
    nonnegative: bool = False
    """Paper law: clip lam0 at 0 (the printed law lets it change sign)."""

    def __post_init__(self) -> None:
        if self.law not in ("bounded", "paper", "none"):
            raise ConfigError(f"observer.adaptation.law: unknown law {self.law!r}")
        if not (self.dead_zone[0] > 0.0 and self.dead_zone[1] > 0.0):
            raise ConfigError("observer.adaptation.dead_zone: must be positive")
        if not (0.0 < self.floor <= 1.0 <= self.ceiling):
            raise ConfigError("observer.adaptation: need 0 < floor <= 1 <= ceiling")
        for name in ("gamma", "max_excess", "leakage", "paper_gamma"):
            if getattr(self, name) < 0.0:
                raise ConfigError(f"observer.adaptation.{name}: must be >= 0")


class HosmSettings(Settings, frozen=True):
    """Settings of the HOSM observer (the scenario's ``[observer]`` table for kind "hosm").

    Units: L rad/s^3, k1 and k2 1/s, singular_threshold m^2, max_damping m.
    """

    L: tuple[float, float] = (50.0, 500.0)
    """Nominal Levant constant per joint (bound on the rate of the lumped disturbance acceleration)."""
    ratios: tuple[float, float, float] = LEVANT_RATIOS
    k1: tuple[float, float] = (0.0, 0.0)
    """The paper's linear gain on s1 in Eq. (7)."""
    k2: tuple[float, float] = (0.0, 0.0)
    """The paper's linear gain on e in Eq. (6)."""
    discretisation: Scheme = "implicit"
    """Default chosen by measurement (``python -m wamrt.bench.estimation``, 500 Hz, true model, F = (8, -6)
    N): implicit settles to 3 % in 0.11 s with 0.002 N RMS error; explicit and homogeneous chatter
    (about 0.25 N RMS, never inside 3 %). With quantised encoders: 0.17 N (implicit) vs 0.26 N RMS."""
    filtering: int = 0
    """Filtering order n_f (0..3) of Levant & Livne's filtering differentiator in each joint's channel: the
    output error q - x1hat is integrated n_f times before the injections, and the gains are those of the
    order 2 + n_f differentiator for the same L (``differentiators.step_filtering_implicit``). Backward
    Euler only (needs ``discretisation = "implicit"``), without the linear gains k1, k2, and with the
    ``bounded`` or ``none`` adaptation (the gains are rebuilt from the adapted L_hat). 0 = the paper's
    observer."""
    adaptation: AdaptationSettings = msgspec.field(default_factory=AdaptationSettings)
    use_compensator: bool = True
    """Add the compensator's dtau to the nominal model inside f."""
    singular_threshold: float = 0.02
    max_damping: float = 0.05
    force_cutoff: float = 0.0
    """Corner (rad/s) of a first-order low-pass on z before the force output (0 = the paper's raw z).
    The observer's own state z is not filtered; only tau_ext_hat and F_ext_hat are."""
    friction: FrictionLaw = "implicit"
    """Nominal Coulomb term of f. ``implicit`` (default): backward Euler of F_c Sgn(qd), Acary-Brogliato
    style: with v = x2hat + h (a + z) the rate predicted without Coulomb friction (a the model acceleration
    without it), the term is F_c sign(v) when |v| > h F_c (M^-1)_ii and v / (h (M^-1)_ii) otherwise
    (the nominal friction stops the joint within the step, as stiction does). Stable at any h, no 2-cycle
    at rest; during stick, friction absorbs the lumped torque up to F_c, so z only moves to the edge of
    the admissible set (the external torque on a stuck joint is observable only up to +-F_c). Measured
    (compare run, identified + network): HOSM force RMS error 1.17 / 1.75 N -> 0.62 / 1.18 N (x / z).
    ``smooth``: F_c sat(x2hat / friction_smoothing),
    the previous default (sgn when friction_smoothing = 0, the paper's literal term)."""
    friction_smoothing: float = 0.1
    """Width (rad/s) of the saturation replacing sgn(x2hat) in the nominal Coulomb term of f; 0 = the
    paper's sgn. Measured: with sgn, an arm at rest makes x2hat toggle sign every step and f chatter by
    2 F_c / M (a 2-cycle of about 0.04 rad/s in x2hat). f is evaluated explicitly, so the saturation's slope
    must satisfy h F_c / (eps M_ii) < 1: 0.01 rad/s still cycles at 500 Hz on q2; 0.1 rad/s is stable."""
    stribeck_smoothing: float = 0.02
    """Width (rad/s) of the saturation sat(x2hat / eps) on the nominal model's Stribeck excess
    (F_s - F_c) exp(-(x2hat/v_s)^2), used when the model has one (identified sets). The Coulomb part stays in
    the implicit set-valued term (half-width F_c: widening the admissible set to F_s at rest let friction
    absorb the contact torque of stuck joints, measured force RMS error 4.98 / 4.07 -> 7.28 / 5.36 % of
    peak), the excess is explicit. Stability of the explicit term: h (F_s - F_c) / (eps M_ii) < 1, about
    eps > 0.018 rad/s on q2 at 500 Hz. Measured (compare run, force error % of peak, x / z): without the
    excess 4.98 / 4.07; eps 0.01 3.38 / 4.27 (q2 cycles: impedance error z 3.7 N); 0.02 3.58 / 2.99;
    0.03 3.88 / 3.44; 0.05 4.04 / 3.21."""

    def __post_init__(self) -> None:
        if self.force_cutoff < 0.0:
            raise ConfigError("observer.force_cutoff: must be >= 0")
        if self.friction not in ("implicit", "smooth"):
            raise ConfigError(f"observer.friction: expected 'implicit' or 'smooth', got {self.friction!r}")
        if self.stribeck_smoothing <= 0.0:
            raise ConfigError("observer.stribeck_smoothing: must be > 0")
        if self.friction_smoothing < 0.0:
            raise ConfigError("observer.friction_smoothing: must be >= 0")
        if self.discretisation not in SCHEMES:
            raise ConfigError(f"observer.discretisation: unknown scheme {self.discretisation!r}")
        if not (self.L[0] > 0.0 and self.L[1] > 0.0):
            raise ConfigError("observer.L: must be positive")
        if min(self.k1) < 0.0 or min(self.k2) < 0.0 or min(self.ratios) <= 0.0:
            raise ConfigError("observer: k1, k2 must be >= 0 and ratios > 0")
        if not (isinstance(self.filtering, int) and 0 <= self.filtering <= 3):
            raise ConfigError(f"observer.filtering: expected an integer 0..3, got {self.filtering!r}")
        if self.filtering > 0:
            if self.discretisation != "implicit":
                raise ConfigError("observer.filtering: needs discretisation = 'implicit'")
            if max(self.k1) > 0.0 or max(self.k2) > 0.0:
                raise ConfigError("observer.filtering: the linear gains k1, k2 must be 0")
            if self.adaptation.law == "paper":
                raise ConfigError("observer.filtering: needs adaptation.law 'bounded' or 'none'")


class GmoSettings(Settings, frozen=True):
    """Settings of the momentum observer (kind "gmo"). K_O in 1/s."""

    K_O: tuple[float, float] = (50.0, 50.0)
    velocity: VelocitySource = "fd"
    """Where qd comes from: the finite-difference baseline or the HOSM observer (its own settings)."""
    use_compensator: bool = True
    singular_threshold: float = 0.02
    max_damping: float = 0.05

    def __post_init__(self) -> None:
        if not (self.K_O[0] > 0.0 and self.K_O[1] > 0.0):
            raise ConfigError(f"observer.K_O: must be positive, got {self.K_O!r}")
        if self.velocity not in ("fd", "hosm"):
            raise ConfigError(f"observer.velocity: expected 'fd' or 'hosm', got {self.velocity!r}")


class FdSettings(Settings, frozen=True):
    """Settings of the finite-difference velocity baseline (kind "fd")."""

    cutoff: float = 180.0
    """Low-pass corner frequency, rad/s (libbarrett's default velocity filter)."""

    def __post_init__(self) -> None:
        if not self.cutoff > 0.0:
            raise ConfigError(f"observer.cutoff: must be positive, got {self.cutoff!r}")
