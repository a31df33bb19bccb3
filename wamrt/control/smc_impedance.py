"""Sliding-mode impedance control (paper Sec. 4.3, Eqs. 24-31; the typos resolved as docs/design.md says).

Frames and units: world x-z; X m, X_d m/s, accelerations m/s^2, forces N (F_ext = force of the environment
on the tool), joint torques N m.

Sliding variable (m/s), per axis of world x-z:

    s = integral of M_d^-1 I_e_hat dt
      = e_v - e_v|_activation + integral of M_d^-1 (B_d e_v + K_d e - F_ext_hat) dt

(with e = X - X_d, e_v = X_d_hat - X_d_d), which needs no acceleration estimate. The law cancels the
nominal Cartesian dynamics M_c X_dd + H and imposes s' = -K_g sw(s):

    a     = X_dd_d - M_d^-1 (B_d e_v + K_d e - F_ext_hat) - K_g sw(s)  [- J w, with observer_injection]
    F_tau = M_c a + H - F_ext_hat,   tau = J^T F_tau + dtau.

``observer_injection`` adds the paper's Eq. (29) terms: e_v is the observer's estimate, and its derivative
is the observer's x2hat' = (model acceleration) + z + w, with w the observer's injection (rad/s^2, per
joint: Levant's correction terms of its Eqs. 6-7). The law above cancels the model acceleration and z; with
the option it also cancels J w (m/s^2), the Cartesian image of the injection, as Eq. (29)'s
-M_c (lam1 |.|^(1/2) sign(.) + K1 (X1 - X1hat)) does, so that s' = -K_g sw(s) holds along the observer's
dynamics. The injection used is the last update's (the next one is not known when the torque is sent).

Switching variants ``sw``:
- ``sign``: sign(s) (the paper's law; chatters at the sampling rate);
- ``boundary``: sat(s / phi), a boundary layer of half-width ``phi`` (m/s);
- ``implicit`` (default): the Acary-Brogliato implicit discretisation. The nominal law makes the predicted
  drift of s zero, so the predicted next value without switching is s_k; the switching term is the
  equivalent control that brings it to zero within ``horizon`` periods, projected onto [-K_g, K_g]:
  K_g sw = proj(s_k / (horizon dt), [-K_g, K_g]). It equals K_g sign(s) far from the surface and is
  continuous near it, so it does not chatter.
"""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.settings import SmcImpedanceSettings, Switching
from wamrt.model import linalg2 as la
from wamrt.model.cartesian import cartesian_terms
from wamrt.model.linalg2 import Vec2


def _sign(v: float) -> float:
    return 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


def switching_term(s: float, k_g: float, mode: Switching, phi: float, dt: float, horizon: float) -> float:
    """K_g sw(s) for one axis (m/s^2); |result| <= k_g for every variant."""
    if mode == "sign":
        return k_g * _sign(s)
    if mode == "boundary":
        return k_g * _clip(s / phi, -1.0, 1.0)
    return _clip(s / (horizon * dt), -k_g, k_g)


class SmcImpedanceController:
    """Sliding-mode impedance controller; see the module docstring for the law."""

    name = "smc"

    def __init__(self, settings: SmcImpedanceSettings | None = None) -> None:
        st = self.settings = settings or SmcImpedanceSettings()
        # The settings as native attributes: the law reads them every cycle.
        self._k_g: Vec2 = st.K_g
        self._mode: Switching = st.switching
        self._phi: float = st.boundary_layer
        self._horizon: float = st.horizon
        self._friction: bool = st.friction
        self._s_limit: float = st.s_limit
        self._injection: bool = st.observer_injection
        self._sigma: Vec2 = (0.0, 0.0)
        """Integral part of s (m/s), seeded so that s = 0 at activation."""
        self._s: Vec2 = (0.0, 0.0)
        self._sw: Vec2 = (0.0, 0.0)
        self._damping = 0.0
        self._active = False

    @staticmethod
    def _velocity_error(inp: ControlInput) -> Vec2:
        xd_hat = la.matvec(inp.terms.J, inp.qd)
        return la.sub(xd_hat, inp.ref.xd)

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Seed s = 0 at the current state (bumpless switch-in)."""
        ev = self._velocity_error(inp)
        self._sigma = (-ev[0], -ev[1])
        self._s = (0.0, 0.0)
        self._sw = (0.0, 0.0)
        self._active = True

    def update(self, inp: ControlInput) -> Vec2:
        if not self._active:
            self.activate(inp, (0.0, 0.0))
        imp = inp.impedance
        t = inp.terms
        ct = cartesian_terms(t, self._friction, inp.friction)
        self._damping = ct.damping
        e = la.sub(t.x, inp.ref.x)
        ev = self._velocity_error(inp)
        f = inp.f_ext
        # r = B_d e_v + K_d e - F_ext_hat (N); M_d^-1 r is the non-inertial part of s'.
        bv = la.matvec(imp.B_d, ev)
        ke = la.matvec(imp.K_d, e)
        r = (bv[0] + ke[0] - f[0], bv[1] + ke[1] - f[1])
        mr = la.matvec(imp.M_d_inv, r)
        sig = self._sigma
        lim = self._s_limit
        s = (_clip(ev[0] + sig[0], -lim, lim), _clip(ev[1] + sig[1], -lim, lim))
        sw = (
            switching_term(s[0], self._k_g[0], self._mode, self._phi, inp.dt, self._horizon),
            switching_term(s[1], self._k_g[1], self._mode, self._phi, inp.dt, self._horizon),
        )
        # Advance the integral with the anti-windup bound applied to s = e_v + sigma.
        dt = inp.dt
        self._sigma = (
            _clip(sig[0] + dt * mr[0], -lim - ev[0], lim - ev[0]),
            _clip(sig[1] + dt * mr[1], -lim - ev[1], lim - ev[1]),
        )
        self._s = s
        self._sw = sw
        xdd_d = inp.ref.xdd
        a = (xdd_d[0] - mr[0] - sw[0], xdd_d[1] - mr[1] - sw[1])
        if self._injection:
            jw = la.matvec(t.J, inp.injection)
            a = (a[0] - jw[0], a[1] - jw[1])
        ma = la.matvec(ct.M_c, a)
        f_tau = (ma[0] + ct.H[0] - f[0], ma[1] + ct.H[1] - f[1])
        tau = la.tmatvec(t.J, f_tau)
        return (tau[0] + inp.dtau[0], tau[1] + inp.dtau[1])

    def deactivate(self) -> None:
        self._active = False
        self._sigma = (0.0, 0.0)
        self._s = (0.0, 0.0)
        self._sw = (0.0, 0.0)

    @property
    def s(self) -> Vec2:
        """Sliding variable of the last update, m/s."""
        return self._s

    @property
    def switching(self) -> Vec2:
        """K_g sw(s) of the last update, m/s^2."""
        return self._sw
