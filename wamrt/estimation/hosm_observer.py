"""Adaptive high-order sliding-mode observer of joint rates and external force (the paper's Eqs. 3-16,
resolved as docs/design.md says).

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

from wamrt.estimation.adaptation import GainAdapter, make_adapter
from wamrt.estimation.base import ObserverOutput
from wamrt.estimation.differentiators import (
    State3,
    filtering_gains,
    step_explicit,
    step_filtering_implicit,
    step_implicit,
)
from wamrt.estimation.settings import HosmSettings
from wamrt.model.cartesian import adaptive_damping, damped_inverse
from wamrt.model.dynamics import DynamicsTerms, compute_all_terms, coulomb_bound
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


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

    - Both joints stuck (the exact c = M v / dt lies in the box): that c, always. Solving each joint on
      M^-1's diagonal instead leaves each stuck joint the other's friction through m01, which near the
      folded arm (the WAM's home pose) is as large as m00: the rate estimates, and from them the
      disturbance estimate, drift away from an arm at rest (a phantom external force of 5-20 N).
    - Otherwise, ``coupled``: the exact law by projected Gauss-Seidel from the per-joint solution (a stuck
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
"""In free motion, the time constant with which a stuck joint's disturbance estimate relaxes to zero, s."""
COULOMB_SWEEPS = 12
"""Projected Gauss-Seidel sweeps of ``coulomb_step`` at most (the 2x2 problem converges in a few)."""


class HosmObserver:
    """The paper's adaptive HOSM observer on a nominal planar WAM model (implements ``Observer``)."""

    name = "hosm"

    def __init__(self, model: PlanarWamModel, settings: HosmSettings | None = None) -> None:
        s = settings or HosmSettings()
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
        self._eps = s.friction_smoothing
        self._singular = s.singular_threshold
        self._max_damping = s.max_damping
        self._hf = -1.0
        self._af = 1.0
        self._nf = s.filtering
        self._Lf = [0.0, 0.0]
        self._af_g: list[tuple[float, ...]] = [(), ()]
        self.free_motion = False
        """The arm is known to move in free space (set by the loop during joint-space moves and a task's
        first moments from rest): the friction model is then the plant's own kind (the whole Stribeck curve
        set-valued, F_s at rest) and a stuck joint beside a moving one gets the exact coupled split
        (``coulomb_step``): what the encoders cannot tell from an external torque is taken as friction.
        Off (contact expected): the Coulomb part set-valued (F_c), the Stribeck excess explicit, each joint
        solved on M^-1's diagonal. Why not the exact split everywhere: docs/design.md, "The observer's
        friction in free space and in contact"."""
        self._terms: DynamicsTerms = compute_all_terms(model, (0.0, 0.0), (0.0, 0.0))
        self._terms_q: Vec2 = (0.0, 0.0)
        self._terms_qd: Vec2 = (0.0, 0.0)
        self.reset((0.0, 0.0))

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Start at q (rad), qd (rad/s) with zero disturbance estimate and nominal gains."""
        self.x1 = [q[0], q[1]]
        self.x2 = [qd[0], qd[1]]
        self.z = [0.0, 0.0]
        self.stuck = (False, False)
        """Per joint: the last step found it stuck in friction (inside the friction set: at rest, the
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

    def _output(self, q: Vec2, injection: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        """Outputs at the measured q; caches M, C x2hat, F, G at (q, x2hat) for the next f."""
        x2 = (self.x2[0], self.x2[1])
        t = compute_all_terms(self.model, q, x2)
        self._terms = t
        self._terms_q = q
        self._terms_qd = x2
        self._M = M = t.M
        eps = self._eps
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
        lam = adaptive_damping(det_j, self._singular, self._max_damping)
        ji = damped_inverse(J, lam)
        f = (ji[0] * te[0] + ji[2] * te[1], ji[1] * te[0] + ji[3] * te[1])  # J^-T tau_ext
        return ObserverOutput(x2, f, te, (self.x1[0], self.x1[1]), injection)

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
        rate0, rate1 = x2[0], x2[1]
        if self._ifr:
            # Backward-Euler Coulomb term of both joints together (see HosmSettings.friction).
            if self.free_motion and self._stribeck:
                # In free motion the whole Stribeck curve is set-valued (F_s at rest): a joint stuck beside a
                # moving one, or creeping, is stuck by up to F_s, not F_c (the torque between the two is the
                # stiction the explicit excess term, sat(x2hat / eps), cannot model at rest).
                fc0 = coulomb_bound(self.model, 0, x2[0])
                fc1 = coulomb_bound(self.model, 1, x2[1])
            else:
                fc0, fc1 = self._fc
            m0, m1 = M[3] / d, M[0] / d
            if self.free_motion:
                # A stuck joint's share of the disturbance relaxes toward zero, before the friction solve (so
                # that friction takes it over, and the implicit step, which keeps a stuck joint on its
                # sample, does not put it back): the encoders cannot tell it from stiction, and in free
                # space none is the likelier; otherwise the estimate keeps the value it had when the joint
                # stuck, the contact force of a moment before, say.
                k = dt / (HELD_RELAX_S + dt)
                if self.stuck[0]:
                    z[0] -= k * z[0]
                if self.stuck[1]:
                    z[1] -= k * z[1]
            v0 = x2[0] + dt * (f[0] + z[0])
            v1 = x2[1] + dt * (f[1] + z[1])
            c0, c1 = coulomb_step(v0, v1, m0, -M[1] / d, m1, fc0, fc1, dt, self.free_motion)
            f = (f[0] - (M[3] * c0 - M[1] * c1) / d, f[1] - (M[0] * c1 - M[2] * c0) / d)
            self.stuck = (-fc0 < c0 < fc0, -fc1 < c1 < fc1)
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
        # The step's own correction of the rate: what moved x2hat beyond the model (f, its friction step
        # included) and the disturbance estimate.
        inj = ((x2[0] - rate0) / dt - f[0] - z[0], (x2[1] - rate1) / dt - f[1] - z[1])
        self._out = self._output(q_meas, inj)
        return self._out

    @property
    def output(self) -> ObserverOutput:
        """The latest output."""
        return self._out

    def cached_terms(self, model: PlanarWamModel, q: Vec2, qd: Vec2) -> DynamicsTerms | None:
        """The terms of ``model`` at (q, qd) if the last update evaluated exactly those (its output is at
        (q_meas, qd_hat) on its own model), else None: the loop then needs no second evaluation."""
        if model is self.model and q == self._terms_q and qd == self._terms_qd:
            return self._terms
        return None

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
