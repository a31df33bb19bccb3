"""Adaptive high-order sliding-mode observer of joint rates and external force (paper-notes section 3).

Per joint i, with e = q_i - x1hat_i (rad), the observer is Levant's second-order differentiator of q_i with
the nominal model acceleration as a known input (non-recursive form, see ``differentiators``):

    x1hat' = x2hat + s1,           s1 = g0 |e|^(2/3) sign(e) + k2 e        (Eq. 6; s1 = x1hat' - x2hat)
    x2hat' = f_i + z + g1 |e|^(1/3) sign(e) + k1 s1                       (Eq. 7; z enters additively)
    z'     = g2 sign(e)                                                   (Eq. 8; sign(s1) = sign(e))

    f = M(q)^-1 (tau + dtau - C(q, x2hat) x2hat - F_v x2hat - F_c sgn(x2hat) - G(q))

(with an identified Stribeck term, F_c sgn(x2hat) is followed by the excess (F_s - F_c) exp(-(x2hat/v_s)^2)
sat(x2hat / stribeck_smoothing); see ``HosmSettings.stribeck_smoothing``)

With k2 = 0 the paper's recursive injection lam1 |s1|^(1/2) sign(s1) equals g1 |e|^(1/3) sign(e) for
g1 = lam1 sqrt(g0). Nominal gains (g0, g1, g2) = (2, 2.12, 1.1) (L^(1/3), L^(2/3), L) with L (rad/s^3) the
bound on |d/dt| of the lumped disturbance acceleration; adapted per joint by ``adaptation``.

z (rad/s^2) converges to xi = M^-1 (J^T F_ext + model error), so tau_ext_hat = M(q) z (N m) and
F_ext_hat = J^-T tau_ext_hat (N, world x-z; the force of the environment on the tool), with J^-1 damped near
the stretched-arm singularity (``wamrt.model.cartesian.adaptive_damping``).

Time convention: ``update(q_k, tau, dt)`` advances the state from t_(k-1) to t_k; tau (and dtau) were
applied over that interval. f is evaluated at (q_(k-1), x2hat_(k-1)); the explicit and homogeneous schemes
use e at t_(k-1), the implicit one at t_k (backward Euler, ``differentiators.step_implicit``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from wamrt.estimation.adaptation import AdaptationSettings, GainAdapter, make_adapter
from wamrt.estimation.base import ObserverOutput
from wamrt.estimation.differentiators import (
    LEVANT_RATIOS,
    SCHEMES,
    Scheme,
    State3,
    filtering_gains,
    step_explicit,
    step_filtering_implicit,
    step_implicit,
)
from wamrt.model.cartesian import adaptive_damping, damped_inverse
from wamrt.model.dynamics import compute_all_terms, coulomb_bound
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel

FrictionLaw = Literal["implicit", "smooth"]


@dataclass(frozen=True, slots=True)
class HosmSettings:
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
    adaptation: AdaptationSettings = field(default_factory=AdaptationSettings)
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

    def validate(self) -> None:
        if self.force_cutoff < 0.0:
            raise ValueError("observer.force_cutoff: must be >= 0")
        if self.friction not in ("implicit", "smooth"):
            raise ValueError(f"observer.friction: expected 'implicit' or 'smooth', got {self.friction!r}")
        if self.stribeck_smoothing <= 0.0:
            raise ValueError("observer.stribeck_smoothing: must be > 0")
        if self.friction_smoothing < 0.0:
            raise ValueError("observer.friction_smoothing: must be >= 0")
        if self.discretisation not in SCHEMES:
            raise ValueError(f"observer.discretisation: unknown scheme {self.discretisation!r}")
        if not (self.L[0] > 0.0 and self.L[1] > 0.0):
            raise ValueError("observer.L: must be positive")
        if min(self.k1) < 0.0 or min(self.k2) < 0.0 or min(self.ratios) <= 0.0:
            raise ValueError("observer: k1, k2 must be >= 0 and ratios > 0")
        if not (isinstance(self.filtering, int) and 0 <= self.filtering <= 3):
            raise ValueError(f"observer.filtering: expected an integer 0..3, got {self.filtering!r}")
        if self.filtering > 0:
            if self.discretisation != "implicit":
                raise ValueError("observer.filtering: needs discretisation = 'implicit'")
            if max(self.k1) > 0.0 or max(self.k2) > 0.0:
                raise ValueError("observer.filtering: the linear gains k1, k2 must be 0")
            if self.adaptation.law == "paper":
                raise ValueError("observer.filtering: needs adaptation.law 'bounded' or 'none'")
        self.adaptation.validate()


def coulomb_step(
    v0: float,
    v1: float,
    m00: float,
    m01: float,
    m11: float,
    fc0: float,
    fc1: float,
    dt: float,
    coupled: bool,
) -> tuple[float, float]:
    """The Coulomb torques (c0, c1) of one backward-Euler step, N m.

    With v (rad/s) the rates the step predicts without Coulomb friction and M^-1 = [[m00, m01], [m01, m11]],
    the rates after the step are v' = v - dt M^-1 c. The exact law asks, per joint, c_i = fc_i sign(v'_i)
    where v'_i != 0 and |c_i| <= fc_i where v'_i = 0 (the joint stops within the step, as stiction does):
    the minimiser of 1/2 dt c^T M^-1 c - c^T v over the box |c_i| <= fc_i.

    - Both joints held (the exact c = M v / dt lies in the box): that c, always. Solving each joint on
      M^-1's diagonal instead leaves each held joint the other's friction through m01, which near the
      folded arm (the WAM's home pose) is as large as m00: the rate estimates, and from them the
      disturbance estimate, drift away from an arm at rest (a phantom external force of 5-20 N).
    - Otherwise, ``coupled``: the exact law by projected Gauss-Seidel from the per-joint solution (a held
      joint beside a moving one); not ``coupled``: each joint on M^-1's diagonal (``HosmSettings.friction``:
      measured better in contact, see ``HosmObserver.free_motion``)."""
    b0 = (v0 * m11 - m01 * v1) / ((m00 * m11 - m01 * m01) * dt)
    b1 = (v1 * m00 - m01 * v0) / ((m00 * m11 - m01 * m01) * dt)
    if -fc0 <= b0 <= fc0 and -fc1 <= b1 <= fc1:
        return b0, b1
    c0 = v0 / (dt * m00)
    c0 = fc0 if c0 > fc0 else (-fc0 if c0 < -fc0 else c0)
    c1 = v1 / (dt * m11)
    c1 = fc1 if c1 > fc1 else (-fc1 if c1 < -fc1 else c1)
    if not coupled:
        return c0, c1
    for _ in range(COULOMB_SWEEPS):
        n0 = (v0 / dt - m01 * c1) / m00
        n0 = fc0 if n0 > fc0 else (-fc0 if n0 < -fc0 else n0)
        n1 = (v1 / dt - m01 * n0) / m11
        n1 = fc1 if n1 > fc1 else (-fc1 if n1 < -fc1 else n1)
        done = abs(n0 - c0) + abs(n1 - c1) < 1e-12
        c0 = n0
        c1 = n1
        if done:
            break
    return c0, c1


HELD_RELAX_S = 0.1
"""In free motion, the time constant with which a held joint's disturbance estimate relaxes to zero, s."""
COULOMB_SWEEPS = 12
"""Projected Gauss-Seidel sweeps of ``coulomb_step`` at most (the 2x2 problem converges in a few)."""


class HosmObserver:
    """The paper's adaptive HOSM observer on a nominal planar WAM model (implements ``Observer``)."""

    name = "hosm"

    def __init__(self, model: PlanarWamModel, settings: HosmSettings | None = None) -> None:
        s = settings or HosmSettings()
        s.validate()
        self.model = model
        self.settings = s
        self._implicit = s.discretisation == "implicit"
        self._taylor = s.discretisation == "homogeneous"
        self._comp = s.use_compensator
        self.adapters: tuple[GainAdapter, GainAdapter] = (
            make_adapter(s.adaptation, s.L[0], 0),
            make_adapter(s.adaptation, s.L[1], 1),
        )
        self._k1 = s.k1
        self._k2 = s.k2
        self._wf = s.force_cutoff
        self._ifr = s.friction == "implicit"
        self._fc = (model.params.fc1, model.params.fc2)
        self._stribeck = model.stribeck
        self._es = s.stribeck_smoothing
        self._hf = -1.0
        self._af = 1.0
        self._nf = s.filtering
        self._Lf = [0.0, 0.0]
        self._af_g: list[tuple[float, ...]] = [(), ()]
        self.free_motion = False
        """The arm is known to move in free space (the daemon's joint-space moves): the friction model is the
        plant's own kind, the whole Stribeck curve set-valued (F_s at rest), and a held joint beside a moving
        one gets the exact coupled split (``coulomb_step``): what the encoders cannot tell from an external
        torque is taken as friction. Off (the task phases, contact expected): the Coulomb part set-valued
        (F_c), the Stribeck excess explicit, each joint's friction solved on M^-1's diagonal, which attributes
        more of a held joint's torque to the environment; in contact, where q1 sits nearly still against the
        surface while q2 slides, the exact split measured worse (16 start poses, paper scenario: force error
        along z 3.0 -> 6.4 % of the peak, median), and so did an F_s-wide set (earlier measurements)."""
        self.reset((0.0, 0.0))

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Start at q (rad), qd (rad/s) with zero disturbance estimate and nominal gains."""
        self.x1 = [q[0], q[1]]
        self.x2 = [qd[0], qd[1]]
        self.z = [0.0, 0.0]
        self.held = (False, False)
        """Per joint: the last step found it held by friction (inside the friction set: at rest, the
        external torque on it observable only beyond stiction). Implicit friction law only."""
        self.zf = [0.0, 0.0]
        self.e = [0.0, 0.0]
        self.s1 = [0.0, 0.0]
        self.w = [[0.0] * self._nf, [0.0] * self._nf]
        self._q = q
        for a in self.adapters:
            a.reset()
        self._g = [a.gains() for a in self.adapters]
        self._out = self._output(q)

    def _output(self, q: Vec2) -> ObserverOutput:
        """Outputs at the measured q; caches M, C x2hat, F, G at (q, x2hat) for the next f."""
        x2 = (self.x2[0], self.x2[1])
        t = compute_all_terms(self.model, q, x2)
        self.terms_at = (q, x2, t)
        """The nominal terms at (q, qd_hat) of the last output, for a caller that needs them too."""
        self._M = M = t.M
        eps = self.settings.friction_smoothing
        if self._ifr:
            p = self.model.params
            fr = (p.fv1 * x2[0], p.fv2 * x2[1])
            if self._stribeck and not self.free_motion:
                fr = (fr[0] + self._excess(0, x2[0]), fr[1] + self._excess(1, x2[1]))
        elif eps > 0.0:
            p = self.model.params
            u0 = x2[0] / eps
            u1 = x2[1] / eps
            u0 = 1.0 if u0 > 1.0 else (-1.0 if u0 < -1.0 else u0)
            u1 = 1.0 if u1 > 1.0 else (-1.0 if u1 < -1.0 else u1)
            fr = (p.fv1 * x2[0] + p.fc1 * u0, p.fv2 * x2[1] + p.fc2 * u1)
            if self._stribeck:
                fr = (fr[0] + self._excess(0, x2[0]), fr[1] + self._excess(1, x2[1]))
        else:
            fr = t.F
        self._n = (t.Cqd[0] + fr[0] + t.G[0], t.Cqd[1] + fr[1] + t.G[1])
        z0, z1 = self.zf if self._wf > 0.0 else self.z
        te = (M[0] * z0 + M[1] * z1, M[2] * z0 + M[3] * z1)
        J = t.J
        det_j = J[0] * J[3] - J[1] * J[2]
        lam = adaptive_damping(det_j, self.settings.singular_threshold, self.settings.max_damping)
        ji = damped_inverse(J, lam)
        f = (ji[0] * te[0] + ji[2] * te[1], ji[1] * te[0] + ji[3] * te[1])  # J^-T tau_ext
        return ObserverOutput(x2, f, te, (self.x1[0], self.x1[1]))

    def _excess(self, i: int, v: float) -> float:
        """The Stribeck excess of joint i at rate v (rad/s), sat(v / stribeck_smoothing) signed, N m."""
        u = v / self._es
        u = 1.0 if u > 1.0 else (-1.0 if u < -1.0 else u)
        return (coulomb_bound(self.model, i, v) - self._fc[i]) * u

    def update(self, q_meas: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        """Advance by dt (s) to the measurement q_meas (rad); tau, dtau (N m) were applied over dt."""
        M = self._M
        n = self._n
        if self._comp:
            r0 = tau[0] + dtau[0] - n[0]
            r1 = tau[1] + dtau[1] - n[1]
        else:
            r0 = tau[0] - n[0]
            r1 = tau[1] - n[1]
        d = M[0] * M[3] - M[1] * M[2]
        f = ((M[3] * r0 - M[1] * r1) / d, (M[0] * r1 - M[2] * r0) / d)
        x1, x2, z, g = self.x1, self.x2, self.z, self._g
        if self._ifr:
            # Backward-Euler Coulomb term of both joints together (see HosmSettings.friction).
            if self.free_motion and self._stribeck:
                # In free motion the whole Stribeck curve is set-valued (F_s at rest): a joint held beside a
                # moving one, or creeping, is held by up to F_s, not F_c (the torque between the two is the
                # stiction the explicit excess term, sat(x2hat / eps), cannot model at rest).
                fc0 = coulomb_bound(self.model, 0, x2[0])
                fc1 = coulomb_bound(self.model, 1, x2[1])
            else:
                fc0, fc1 = self._fc
            m0, m1 = M[3] / d, M[0] / d
            if self.free_motion:
                # A held joint's share of the disturbance relaxes toward zero, before the friction solve (so
                # that friction takes it over, and the implicit step, which keeps a held joint on its
                # sample, does not put it back): the encoders cannot tell it from stiction, and in free
                # space none is the likelier; otherwise the estimate keeps the value it had when the joint
                # stuck, the contact force of a moment before, say.
                k = dt / (HELD_RELAX_S + dt)
                if self.held[0]:
                    z[0] -= k * z[0]
                if self.held[1]:
                    z[1] -= k * z[1]
            v0 = x2[0] + dt * (f[0] + z[0])
            v1 = x2[1] + dt * (f[1] + z[1])
            c0, c1 = coulomb_step(v0, v1, m0, -M[1] / d, m1, fc0, fc1, dt, self.free_motion)
            f = (f[0] - (M[3] * c0 - M[1] * c1) / d, f[1] - (M[0] * c1 - M[2] * c0) / d)
            self.held = (-fc0 < c0 < fc0, -fc1 < c1 < fc1)
        for i in (0, 1):
            g0, g1, g2 = g[i]
            if self._nf > 0:
                L_hat = self.adapters[i].scale()
                if L_hat != self._Lf[i]:
                    self._af_g[i] = filtering_gains(L_hat, 2 + self._nf)
                    self._Lf[i] = L_hat
                xs = [*self.w[i], x1[i], x2[i], z[i]]
                _, _, s1 = step_filtering_implicit(xs, q_meas[i], f[i], dt, self._af_g[i], self._nf)
                self.w[i] = xs[: self._nf]
                x1[i], x2[i], z[i] = xs[self._nf :]
                e = q_meas[i] - x1[i]
            elif self._implicit:
                x1[i], x2[i], z[i], e, s1 = step_implicit(
                    x1[i], x2[i], z[i], q_meas[i], f[i], dt, g0, g1, g2, self._k1[i], self._k2[i]
                )
            else:
                e = self._q[i] - x1[i]
                x1[i], x2[i], z[i], s1 = step_explicit(
                    x1[i], x2[i], z[i], e, f[i], dt, g0, g1, g2, self._k1[i], self._k2[i], self._taylor
                )
            self.e[i] = e
            self.s1[i] = s1
            g[i] = self.adapters[i].update(e, s1, dt)
        if self._wf > 0.0:
            if dt != self._hf:
                self._af = 1.0 - math.exp(-self._wf * dt)
                self._hf = dt
            zf, af = self.zf, self._af
            zf[0] += af * (z[0] - zf[0])
            zf[1] += af * (z[1] - zf[1])
        self._q = q_meas
        self._out = self._output(q_meas)
        return self._out

    @property
    def output(self) -> ObserverOutput:
        """The latest output."""
        return self._out

    @property
    def injection_gains(self) -> list[State3]:
        """The injection gains (g0, g1, g2) per joint, as the last update used them."""
        return self._g

    def gains(self) -> dict[str, list[float]]:
        """Current gains per joint: L_hat (rad/s^3) and the injection gains g0, g1, g2."""
        g = self._g
        return {
            "L": [self.adapters[0].scale(), self.adapters[1].scale()],
            "g0": [g[0][0], g[1][0]],
            "g1": [g[0][1], g[1][1]],
            "g2": [g[0][2], g[1][2]],
        }
