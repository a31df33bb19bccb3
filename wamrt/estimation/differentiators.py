"""Levant's second-order robust exact differentiator (RED), three discretisations, plain floats; and
Levant & Livne's filtering differentiator of any order (backward Euler, ``FilteringDifferentiator``, at the
end of the module).

Continuous law (non-recursive form, e = y - z0 the output error, phi_p(e) = |e|^p sign(e)):

    z0' = z1 + s1,                     s1 = g0 phi_{2/3}(e) + c2 e
    z1' = u + z2 + g1 phi_{1/3}(e) + c1 s1
    z2' = g2 sign(e)

z0, z1, z2 estimate y, y', y'' (y'' - u when a known input ``u`` drives the second derivative, as in the
observer where u is the nominal model acceleration and z2 the lumped disturbance). Levant's gains for this
order are (g0, g1, g2) = (2 L^(1/3), 2.12 L^(2/3), 1.1 L) with L >= |y'''| (``levant_gains``). The linear
gains c1, c2 (the paper's k1, k2, 1/s) default to 0. With c2 = 0 the form equals the recursive one
(x2hat' = ... + lam1 |s1|^(1/2) sign(s1)) with lam1 = g1 / sqrt(g0) = 1.5 L^(1/2).

Time convention: the state z always refers to the time of the latest sample. ``update(y, h)`` receives the
sample at the new time and advances z over h:

- ``explicit``: forward Euler; the injections use the error at the state's time (the previous sample).
- ``homogeneous``: Livne & Levant's homogeneous discrete differentiator: forward Euler plus the Taylor term
  h^2/2 (z2 + u) in the z0 update. Velocity error O(h^2) instead of O(h).
- ``implicit``: backward Euler (Acary-Brogliato): the injections use e at the new time, which solves the
  scalar generalised equation

      e + h s1(e) + h^2 (g1 phi_{1/3}(e) + c1 s1(e)) + h^3 g2 Sgn(e)  contains  b,
      b = y - z0 - h z1 - h^2 (z2 + u),

  a cubic with positive coefficients in r = |e|^(1/3), solved by Newton from an upper bound (monotone
  convergence). When |b| <= h^3 g2 the solution is e = 0 with Sgn(e) = b / (h^3 g2): z0 lands on the sample
  and the output does not chatter whatever the gains. The price: inside that set the estimates are backward
  differences of the samples, so the velocity error is O(h) (like ``explicit``) and sample noise passes.
"""

from __future__ import annotations

import math
from typing import Literal

Scheme = Literal["explicit", "homogeneous", "implicit"]
SCHEMES: tuple[Scheme, ...] = ("explicit", "homogeneous", "implicit")

LEVANT_RATIOS: tuple[float, float, float] = (2.0, 2.12, 1.1)
"""Levant's non-recursive gains for order 2, applied to L^(1/3), L^(2/3), L."""

State3 = tuple[float, float, float]


def levant_gains(L: float, ratios: tuple[float, float, float] = LEVANT_RATIOS) -> State3:
    """(g0, g1, g2) = ratios * (L^(1/3), L^(2/3), L); L bounds |y'''| (units of y / s^3)."""
    if not L > 0.0:
        raise ValueError(f"L must be positive, got {L!r}")
    c = math.cbrt(L)
    return (ratios[0] * c, ratios[1] * c * c, ratios[2] * L)


def step_explicit(
    z0: float,
    z1: float,
    z2: float,
    e: float,
    u: float,
    h: float,
    g0: float,
    g1: float,
    g2: float,
    c1: float = 0.0,
    c2: float = 0.0,
    taylor: bool = False,
) -> tuple[float, float, float, float]:
    """One forward-Euler (``taylor=False``) or homogeneous (``taylor=True``) step with the error e = y - z0
    at the state's time. Returns (z0, z1, z2, s1) with s1 = z0' - z1 the first injection."""
    r = math.cbrt(e)
    s1 = g0 * r * r * (1.0 if e >= 0.0 else -1.0) + c2 * e if e != 0.0 else 0.0
    sg = 1.0 if e > 0.0 else (-1.0 if e < 0.0 else 0.0)
    a = u + z2
    n0 = z0 + h * (z1 + s1)
    if taylor:
        n0 += 0.5 * h * h * a
    n1 = z1 + h * (a + g1 * r + c1 * s1)
    n2 = z2 + h * g2 * sg
    return (n0, n1, n2, s1)


def solve_implicit(
    b: float, h: float, g0: float, g1: float, g2: float, c1: float = 0.0, c2: float = 0.0
) -> tuple[float, float]:
    """Solve e + h s1(e) + h^2 (g1 phi_{1/3}(e) + c1 s1(e)) + h^3 g2 Sgn(e) contains b.

    Returns (e, S) with S in Sgn(e) (S = b / (h^3 g2) in the dead zone). Gains must be >= 0.
    """
    d = h * h * h * g2
    ab = abs(b)
    if ab <= d:
        return (0.0, b / d if d > 0.0 else 0.0)
    rhs = ab - d
    a3 = 1.0 + h * c2 + h * h * c1 * c2
    a2 = h * g0 * (1.0 + h * c1)
    a1 = h * h * g1
    # Upper bound: the root of each single term alone; Newton on a convex increasing cubic from the right
    # converges monotonically.
    r = math.cbrt(rhs / a3)
    if a2 > 0.0:
        r = min(r, math.sqrt(rhs / a2))
    if a1 > 0.0:
        r = min(r, rhs / a1)
    for _ in range(60):
        p = ((a3 * r + a2) * r + a1) * r - rhs
        dp = (3.0 * a3 * r + 2.0 * a2) * r + a1
        if dp <= 0.0:
            break
        step = p / dp
        r -= step
        if step <= 1e-13 * r or r <= 0.0:
            break
    if r < 0.0:
        r = 0.0
    e = r * r * r
    return (e if b > 0.0 else -e, 1.0 if b > 0.0 else -1.0)


def step_implicit(
    z0: float,
    z1: float,
    z2: float,
    y: float,
    u: float,
    h: float,
    g0: float,
    g1: float,
    g2: float,
    c1: float = 0.0,
    c2: float = 0.0,
) -> tuple[float, float, float, float, float]:
    """One backward-Euler step with the sample y at the new time. Returns (z0, z1, z2, e, s1), e and s1
    at the new time."""
    b = y - z0 - h * z1 - h * h * (z2 + u)
    e, sg = solve_implicit(b, h, g0, g1, g2, c1, c2)
    r = math.cbrt(e)
    s1 = g0 * r * r * (1.0 if e >= 0.0 else -1.0) + c2 * e if e != 0.0 else 0.0
    n2 = z2 + h * g2 * sg
    n1 = z1 + h * (u + n2 + g1 * r + c1 * s1)
    n0 = z0 + h * (n1 + s1)
    return (n0, n1, n2, e, s1)


class LevantDifferentiator:
    """Second-order RED of one scalar channel: estimates of y, y', y'' from samples of y.

    Units: y in any unit U, derivatives U/s and U/s^2, L in U/s^3, h in s.
    """

    __slots__ = ("_y", "c1", "c2", "g0", "g1", "g2", "scheme", "z0", "z1", "z2")

    def __init__(
        self,
        L: float = 1.0,
        scheme: Scheme = "homogeneous",
        ratios: tuple[float, float, float] = LEVANT_RATIOS,
        linear: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"unknown scheme {scheme!r} (known: {', '.join(SCHEMES)})")
        self.scheme: Scheme = scheme
        self.g0, self.g1, self.g2 = levant_gains(L, ratios)
        self.c1, self.c2 = linear
        self.z0 = self.z1 = self.z2 = 0.0
        self._y = 0.0

    def set_gains(self, g0: float, g1: float, g2: float) -> None:
        """Replace the injection gains (adaptive use)."""
        self.g0, self.g1, self.g2 = g0, g1, g2

    def reset(self, y0: float, d1: float = 0.0, d2: float = 0.0) -> None:
        """Start at the sample y0 with derivative estimates d1, d2."""
        self.z0, self.z1, self.z2 = y0, d1, d2
        self._y = y0

    def update(self, y: float, h: float, u: float = 0.0) -> State3:
        """Advance by h (s) to the new sample y; ``u`` is a known input to the second derivative over the
        step. Returns (y, y', y'') estimates at the new sample's time."""
        if self.scheme == "implicit":
            self.z0, self.z1, self.z2, _, _ = step_implicit(
                self.z0, self.z1, self.z2, y, u, h, self.g0, self.g1, self.g2, self.c1, self.c2
            )
        else:
            self.z0, self.z1, self.z2, _ = step_explicit(
                self.z0,
                self.z1,
                self.z2,
                self._y - self.z0,
                u,
                h,
                self.g0,
                self.g1,
                self.g2,
                self.c1,
                self.c2,
                self.scheme == "homogeneous",
            )
        self._y = y
        return (self.z0, self.z1, self.z2)


# --- Filtering differentiator (Levant & Livne 2020; Levant & Yu 2018) -------------------------------------

RECURSIVE_LAMBDAS: tuple[float, ...] = (1.1, 1.5, 2.0, 3.0, 5.0, 7.0, 10.0, 12.0)
"""Levant's recursive parameters lambda_0..lambda_7 (Levant 2018, Levant & Livne 2020), valid for the
differentiator of order up to 7; a filtering differentiator of order n with n_f filtering stages uses those
of order n + n_f."""


def nonrecursive_ratios(m: int, lambdas: tuple[float, ...] = RECURSIVE_LAMBDAS) -> tuple[float, ...]:
    """The non-recursive gain ratios kappa_0..kappa_m of the order-m differentiator from the recursive
    lambdas: kappa_0 = lambda_m, kappa_j = lambda_(m-j) kappa_(j-1)^((m-j)/(m-j+1)). Order 2 gives
    (2, 2.12, 1.1) (``LEVANT_RATIOS``), order 3 (3, 4.16, 3.06, 1.1)."""
    if not 0 <= m < len(lambdas):
        raise ValueError(f"order must be in 0..{len(lambdas) - 1}, got {m!r}")
    k = [lambdas[m]]
    for j in range(1, m + 1):
        k.append(lambdas[m - j] * k[-1] ** ((m - j) / (m - j + 1)))
    return tuple(k)


def filtering_gains(L: float, m: int, ratios: tuple[float, ...] | None = None) -> tuple[float, ...]:
    """Injection gains a_j = kappa_j L^((j+1)/(m+1)), j = 0..m, of the order-m differentiator (m = n + n_f);
    L bounds |y^(n+1)| of the differentiated signal (units of y / s^(n+1))."""
    if not L > 0.0:
        raise ValueError(f"L must be positive, got {L!r}")
    r = ratios if ratios is not None else nonrecursive_ratios(m)
    if len(r) != m + 1:
        raise ValueError(f"need {m + 1} ratios for order {m}, got {len(r)}")
    return tuple(r[j] * L ** ((j + 1) / (m + 1)) for j in range(m + 1))


def solve_implicit_order(b: float, h: float, a: tuple[float, ...]) -> tuple[float, float]:
    """Solve e + sum_(j<m) h^(j+1) a_j phi_((m-j)/(m+1))(e) + h^(m+1) a_m Sgn(e) contains b, m = len(a) - 1.

    The backward-Euler output-error equation of the order-m differentiator (for m = 2 the same as
    ``solve_implicit`` without linear gains). With r = |e|^(1/(m+1)) it is a polynomial of degree m + 1 with
    positive coefficients, solved by Newton from an upper bound (monotone convergence). Returns (e, S) with
    S in Sgn(e); S = b / (h^(m+1) a_m) in the dead zone |b| <= h^(m+1) a_m, where e = 0.
    """
    m = len(a) - 1
    d = h ** (m + 1) * a[m]
    ab = abs(b)
    if ab <= d:
        return (0.0, b / d if d > 0.0 else 0.0)
    rhs = ab - d
    # c[p] multiplies r^p, p = 1..m+1 (c[m+1] = 1); term j of the sum has power m - j.
    c = [0.0] * (m + 2)
    c[m + 1] = 1.0
    hp = h
    for j in range(m):
        c[m - j] = hp * a[j]
        hp *= h
    r = rhs ** (1.0 / (m + 1))
    for p in range(1, m + 1):
        if c[p] > 0.0:
            r = min(r, (rhs / c[p]) ** (1.0 / p))
    for _ in range(80):
        pv = 0.0
        dv = 0.0
        for p in range(m + 1, 0, -1):  # Horner for sum c_p r^p and its derivative
            pv = (pv + c[p]) * r
            dv = dv * r + p * c[p]
        pv -= rhs
        if dv <= 0.0:
            break
        step = pv / dv
        r -= step
        if step <= 1e-13 * r or r <= 0.0:
            break
    if r < 0.0:
        r = 0.0
    e = r ** (m + 1)
    return (e if b > 0.0 else -e, 1.0 if b > 0.0 else -1.0)


def _phi(e: float, p: float) -> float:
    """|e|^p sign(e)."""
    if e > 0.0:
        return e**p
    if e < 0.0:
        return -((-e) ** p)
    return 0.0


def step_filtering_implicit(
    x: list[float], y: float, u: float, h: float, a: tuple[float, ...], nf: int
) -> tuple[float, float, float]:
    """One backward-Euler step of the filtering differentiator, in place on its state.

    State x = (w_1..w_nf, z_0..z_n), m = n + nf = len(x) - 1 = len(a) - 1; e the output error (e = y - z_0
    when nf = 0, e = -w_1 otherwise). Continuous law (Levant & Livne 2020, written with e = -sigma):

        w_j'  = a_(j-1) phi(e) + w_(j+1)                j = 1..nf-1
        w_nf' = a_(nf-1) phi(e) + z_0 - y               (w_1: the nf-fold integral of z_0 - y)
        z_i'  = a_(nf+i) phi(e) + z_(i+1) (+ u if i = n-1)
        z_n'  = a_m Sgn(e),       phi = phi_((m-j)/(m+1)) for the level j = 0..m

    i.e. the order-m differentiator of the nf-fold integral of y, whose first nf outputs are dropped. The
    injections use e at the new time and y is the new sample; the error equation is ``solve_implicit_order``.
    Returns (e, S, s) with S in Sgn(e) and s = a_nf phi(e) the injection on z_0 (z_0' - z_1).
    """
    m = len(x) - 1
    # Predictor: the update with every injection set to zero, from the top level down.
    p = x[m]
    for j in range(m - 1, -1, -1):
        v = p
        if j == m - 1:
            v += u
        if j == nf - 1:
            v -= y
        p = x[j] + h * v
    b = y - p if nf == 0 else -p
    e, sg = solve_implicit_order(b, h, a)
    # Corrector, top level down, with the injections at the new e.
    x[m] += h * a[m] * sg
    for j in range(m - 1, -1, -1):
        v = x[j + 1] + a[j] * _phi(e, (m - j) / (m + 1))
        if j == m - 1:
            v += u
        if j == nf - 1:
            v -= y
        x[j] += h * v
    return (e, sg, a[nf] * _phi(e, (m - nf) / (m + 1)))


class FilteringDifferentiator:
    """Levant's filtering differentiator of order n with nf filtering stages, backward Euler, one scalar
    channel: estimates of y, y', ..., y^(n) from samples of y corrupted by noise.

    nf = 0 is the standard implicit differentiator (``LevantDifferentiator(scheme="implicit")`` for n = 2).
    With nf >= 1 the output error is integrated nf times before it reaches the discontinuous injections, so
    noise with a small local average (quantisation of a moving signal, zero-mean sensor noise) is filtered
    while exactness on noise-free signals with |y^(n+1)| <= L is kept (Levant & Livne 2020, Theorem 1).
    Gains: those of the order n + nf differentiator for the same L (``filtering_gains``).
    """

    __slots__ = ("a", "n", "nf", "x")

    def __init__(self, L: float = 1.0, n: int = 2, nf: int = 1) -> None:
        if n < 1 or nf < 0:
            raise ValueError(f"need n >= 1 and nf >= 0, got n={n!r}, nf={nf!r}")
        self.n = n
        self.nf = nf
        self.a = filtering_gains(L, n + nf)
        self.x = [0.0] * (n + nf + 1)

    def set_L(self, L: float) -> None:
        """Replace the gains by those for the Levant constant L (adaptive use)."""
        self.a = filtering_gains(L, self.n + self.nf)

    def reset(self, y0: float, *derivatives: float) -> None:
        """Start at the sample y0 with derivative estimates (y', y'', ...; missing ones 0) and w = 0."""
        self.x = [0.0] * self.nf + [y0] + [0.0] * self.n
        for i, d in enumerate(derivatives[: self.n]):
            self.x[self.nf + 1 + i] = d

    def update(self, y: float, h: float, u: float = 0.0) -> tuple[float, ...]:
        """Advance by h (s) to the new sample y; ``u`` a known input to y^(n). Returns (y, y', ..., y^(n))
        estimates at the new sample's time."""
        step_filtering_implicit(self.x, y, u, h, self.a, self.nf)
        return tuple(self.x[self.nf :])
