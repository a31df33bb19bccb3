"""Least-squares identification of the planar WAM's base parameters (paper Sec. 3, Eq. 1).

Linear-in-parameters form tau = Y(q, qd, qdd) theta, theta = BASE_NAMES below:

    a, c       inertia: M11 = a + 2 b cos(q2 + delta) (+ rotor1 in a), M12 = c + b cos(q2 + delta),
               M22 = c + rotor2
    pc, ps     b cos(delta), b sin(delta), kg m^2
    A, B       shoulder gravity: g1a sin(q1 + beta1) + g1b sin(q1 + alpha1) = A sin q1 + B cos q1, N m
    C, D       forearm gravity: g2 sin(q1 + q2 + beta2) = C sin(q1 + q2) + D cos(q1 + q2), N m
    fv1, fc1, fv2, fc2   viscous (N m s/rad) and Coulomb (N m) friction
    rotor2     reflected rotor inertia of joint 2 beyond c, kg m^2

Units: q rad, qd rad/s, qdd rad/s^2, tau N m. The base parameters define a ``PlanarWamModel`` exactly
(``base_model``: the derived constants are set directly, so kinematics, M, C, G and friction equal the
regression's); ``physical_params`` maps them back to a ``PlanarWamParams`` (masses from a prior set,
first moments and inertias from theta) for reporting and for consumers that need a parameter set.

Excitation (``excitation_run``): in free space (surface disabled), a sum of sines per joint inside the
joint limits and around the paper's workspace (see ``ExcitationSettings`` for the design), tracked by a
stiff joint PD plus the datasheet model's inverse dynamics at the reference motion, using only the
quantised encoder readings. Offline q_d and q_dd: zero-phase Gaussian smoothing + central differences
(default; the measured torque gets the same smoother), or Levant's robust differentiator run forward and
backward in time (``derivatives = "levant"``). The control loop's compensator input comes from the
online observer instead; this offline smoother is for identification and training data only.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wamrt.model.dynamics import compute_all_terms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS, PlanarWamParams

BASE_NAMES = ("a", "c", "pc", "ps", "A", "B", "C", "D", "fv1", "fc1", "fv2", "fc2", "rotor2")


def regressor(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Y with shape (2 n, 13) for samples q, qd, qdd of shape (n, 2); rows 2k, 2k+1 are joints 1, 2 of
    sample k (so Y theta interleaves tau1, tau2)."""
    q1, q2 = q[:, 0], q[:, 1]
    d1, d2 = qd[:, 0], qd[:, 1]
    a1, a2 = qdd[:, 0], qdd[:, 1]
    c2, s2 = np.cos(q2), np.sin(q2)
    phi = q1 + q2
    h1 = d2 * (2.0 * d1 + d2)
    n = q.shape[0]
    Y = np.zeros((2 * n, len(BASE_NAMES)))
    r1 = Y[0::2]
    r2 = Y[1::2]
    r1[:, 0] = a1
    r1[:, 1] = a2
    r1[:, 2] = c2 * (2.0 * a1 + a2) - s2 * h1
    r1[:, 3] = -s2 * (2.0 * a1 + a2) - c2 * h1
    r1[:, 4] = -np.sin(q1)
    r1[:, 5] = -np.cos(q1)
    r1[:, 6] = -np.sin(phi)
    r1[:, 7] = -np.cos(phi)
    r1[:, 8] = d1
    r1[:, 9] = np.sign(d1)
    r2[:, 1] = a1 + a2
    r2[:, 2] = c2 * a1 + s2 * d1 * d1
    r2[:, 3] = -s2 * a1 + c2 * d1 * d1
    r2[:, 6] = -np.sin(phi)
    r2[:, 7] = -np.cos(phi)
    r2[:, 10] = d2
    r2[:, 11] = np.sign(d2)
    r2[:, 12] = a2
    return Y


def base_parameters(model: PlanarWamModel) -> np.ndarray:
    """theta of a model (rotor1 folded into a)."""
    p = model.params
    return np.array(
        [
            model.a + p.rotor1,
            model.c,
            model.b * math.cos(model.delta),
            model.b * math.sin(model.delta),
            model.g1a * math.cos(model.beta1) + model.g1b * math.cos(model.alpha1),
            model.g1a * math.sin(model.beta1) + model.g1b * math.sin(model.alpha1),
            model.g2 * math.cos(model.beta2),
            model.g2 * math.sin(model.beta2),
            p.fv1,
            p.fc1,
            p.fv2,
            p.fc2,
            p.rotor2,
        ]
    )


def physical_params(
    theta: np.ndarray, prior: PlanarWamParams = DATASHEET_PARAMS, name: str = "identified"
) -> PlanarWamParams:
    """A ``PlanarWamParams`` reproducing theta's gravity and the inertias a, c exactly (masses taken from
    ``prior``, which the base parameters cannot separate from the COM distances); the Coriolis coupling b
    then follows from the gravity-identified forearm first moment (the regression's pc, ps are not used)."""
    t = dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True))
    g = prior.gravity
    geo = PlanarWamModel.from_params(prior)
    l1, alpha1 = geo.l1, geo.alpha1
    m2 = prior.m2
    # Forearm first moment m2 (c2u, c2v) from C, D: g2 (cos b2, sin b2) with (u, v) = r (sin b, cos b).
    g2 = math.hypot(t["C"], t["D"])
    beta2 = math.atan2(t["D"], t["C"])
    r2 = g2 / (g * m2)
    c2u, c2v = r2 * math.sin(beta2), r2 * math.cos(beta2)
    I2 = t["c"] - m2 * r2 * r2
    # Upper-arm first moment from A, B minus the forearm's point-mass contribution at the elbow.
    ax = t["A"] / g - m2 * l1 * math.cos(alpha1)
    bx = t["B"] / g - m2 * l1 * math.sin(alpha1)
    m1 = prior.m1
    r1 = math.hypot(ax, bx) / m1
    beta1 = math.atan2(bx, ax)
    c1u, c1v = r1 * math.sin(beta1), r1 * math.cos(beta1)
    I1 = t["a"] - m1 * r1 * r1 - t["c"] - m2 * l1 * l1
    return dataclasses.replace(
        prior,
        name=name,
        m1=m1,
        c1u=c1u,
        c1v=c1v,
        I1=I1,
        m2=m2,
        c2u=c2u,
        c2v=c2v,
        I2=I2,
        fv1=t["fv1"],
        fc1=t["fc1"],
        fv2=t["fv2"],
        fc2=t["fc2"],
        rotor1=0.0,
        rotor2=t["rotor2"],
    )


def base_model(theta: np.ndarray, params: PlanarWamParams | None = None) -> PlanarWamModel:
    """A ``PlanarWamModel`` whose dynamics equal Y theta exactly (g1b = 0, the shoulder gravity carried by
    g1a and beta1). ``params`` supplies geometry and is stored for reference (default: physical_params)."""
    t = dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True))
    p = params or physical_params(theta)
    p = dataclasses.replace(
        p, fv1=t["fv1"], fc1=t["fc1"], fv2=t["fv2"], fc2=t["fc2"], rotor1=0.0, rotor2=t["rotor2"]
    )
    geo = PlanarWamModel.from_params(p)
    return dataclasses.replace(
        geo,
        a=t["a"],
        c=t["c"],
        b=math.hypot(t["pc"], t["ps"]),
        delta=math.atan2(t["ps"], t["pc"]),
        g1a=math.hypot(t["A"], t["B"]),
        beta1=math.atan2(t["B"], t["A"]),
        g1b=0.0,
        g2=math.hypot(t["C"], t["D"]),
        beta2=math.atan2(t["D"], t["C"]),
    )


def model_torque(model: PlanarWamModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
    """Inverse dynamics (n, 2), N m, of a model on sample arrays (free space)."""
    out = np.zeros_like(q)
    for k in range(q.shape[0]):
        qk = (float(q[k, 0]), float(q[k, 1]))
        vk = (float(qd[k, 0]), float(qd[k, 1]))
        t = compute_all_terms(model, qk, vk)
        a0, a1 = float(qdd[k, 0]), float(qdd[k, 1])
        out[k, 0] = t.M[0] * a0 + t.M[1] * a1 + t.Cqd[0] + t.G[0] + t.F[0]
        out[k, 1] = t.M[2] * a0 + t.M[3] * a1 + t.Cqd[1] + t.G[1] + t.F[1]
    return out


def least_squares(
    q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, min_speed: float = 0.15
) -> tuple[np.ndarray, float]:
    """theta minimising |Y theta - tau| (joint rows scaled to equal RMS) and cond(Y).

    Rows of a joint slower than ``min_speed`` (rad/s) are left out: near velocity reversals stiction and the
    Stribeck peak, which the Coulomb + viscous model cannot represent, would bias the inertial parameters
    (their torque is 0.2-0.7 N m here, the Stribeck excess 0.3-0.4 N m)."""
    Y = regressor(q, qd, qdd)
    y = tau.reshape(-1)
    w = np.ones(2 * q.shape[0])
    s = np.sqrt(np.mean(tau * tau, axis=0))
    w[0::2] = (np.abs(qd[:, 0]) >= min_speed) / max(s[0], 1e-9)
    w[1::2] = (np.abs(qd[:, 1]) >= min_speed) / max(s[1], 1e-9)
    Yw = Y * w[:, None]
    theta, *_ = np.linalg.lstsq(Yw, y * w, rcond=None)
    return theta, float(np.linalg.cond(Yw))


# -- excitation --------------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class ExcitationSettings:
    """A sum of sines per joint, q_i(t) = center_i + sum_k amp_ik sin(2 pi f_ik t + phase_ik), faded in
    over ``ramp_s``. Units: rad, Hz, s.

    Design (issue 3): one dominant sine per joint carrying about half the velocity amplitude, so most
    velocity reversals are quick zero crossings at a large acceleration (both signs) and slow plateaus,
    where the Stribeck curve's negative slope makes the joint stick-slip, are rare (the reference is
    slower than 0.05 rad/s while accelerating less than 0.3 rad/s^2 for 0.4-2 % of the time); the two
    joints' incommensurate frequencies excite the q2-dependent inertia and Coriolis terms. The previous
    design (three comparable sines, joint-2 PD 40 / 2) left joint 2 stuck 36 % of the time.
    Range (default centre and amplitudes): q1 in [-2.06, -0.44], q2 in [1.53, 2.87] rad, inside the limits
    (q1 in [-2.2, 2.0], q2 in [-0.9, 3.15]) and far from the stretched-arm singularity q2 = 0.21; |qd| up
    to about 1.3 rad/s.
    """

    center: tuple[float, float] = (-1.25, 2.2)
    amplitudes: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.6, 0.15, 0.06),
        (0.5, 0.12, 0.05),
    )
    frequencies: tuple[tuple[float, float, float], tuple[float, float, float]] = (
        (0.17, 0.41, 0.83),
        (0.23, 0.53, 0.97),
    )
    duration: float = 60.0
    ramp_s: float = 2.0
    rate_hz: float = 500.0
    kp: tuple[float, float] = (600.0, 300.0)
    """Joint PD stiffness, N m/rad (a stiff loop keeps the stiction phases at reversals short)."""
    kd: tuple[float, float] = (50.0, 8.0)
    """Joint PD damping, N m s/rad. Joint 2's must exceed the Stribeck curve's steepest negative slope,
    (F_s - F_c) sqrt(2/e) / v_s, about 7 N m s/rad, or slow sliding is unstable (stick-slip)."""
    L: tuple[float, float] = (60.0, 200.0)
    """Levant constants of the offline differentiators (rad/s^3)."""
    derivatives: str = "gaussian"
    """Offline q_d, q_dd: ``gaussian`` (zero-phase smoothing + central differences) or ``levant``."""
    smoothing_samples: int = 5
    """Standard deviation of the zero-phase Gaussian smoother, samples (10 ms at 500 Hz)."""
    velocity_cutoff: float = 180.0
    """Low-pass cut-off of the tracking loop's finite-difference velocity, rad/s."""
    friction_feedforward: str = "reference"
    """Nominal friction in the tracking loop's feed-forward at the ``reference`` velocity (no stiction
    phase waiting for the PD to build up the breakaway torque) or at the ``estimate``."""


def excitation_reference(st: ExcitationSettings, seed: int) -> Callable[[float], tuple[Vec2, Vec2, Vec2]]:
    """q_ref(t), qd_ref(t), qdd_ref(t) with phases drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(2, 3))
    comps = [
        [(st.amplitudes[i][k], 2.0 * math.pi * st.frequencies[i][k], float(phases[i, k])) for k in range(3)]
        for i in range(2)
    ]

    def ref(t: float) -> tuple[Vec2, Vec2, Vec2]:
        r = min(1.0, t / st.ramp_s) if st.ramp_s > 0 else 1.0
        # Smoothstep fade keeps the reference C1 at the start.
        w = r * r * (3.0 - 2.0 * r)
        dw = (6.0 * r - 6.0 * r * r) / st.ramp_s if r < 1.0 else 0.0
        out_q, out_v, out_a = [], [], []
        for i in range(2):
            p = v = a = 0.0
            for amp, om, ph in comps[i]:
                s, c = math.sin(om * t + ph), math.cos(om * t + ph)
                p += amp * s
                v += amp * om * c
                a -= amp * om * om * s
            out_q.append(st.center[i] + w * p)
            out_v.append(w * v + dw * p)
            out_a.append(w * a + 2.0 * dw * v)
        return (out_q[0], out_q[1]), (out_v[0], out_v[1]), (out_a[0], out_a[1])

    return ref


def gaussian_smooth(x: np.ndarray, sigma: int) -> np.ndarray:
    """Zero-phase Gaussian smoothing (``sigma`` samples, kernel +-4 sigma, edges held) of each column."""
    k = np.arange(-4 * sigma, 4 * sigma + 1)
    g = np.exp(-0.5 * (k / sigma) ** 2)
    g /= g.sum()
    pad = 4 * sigma
    cols = [np.convolve(np.pad(x[:, i], pad, mode="edge"), g, mode="valid") for i in range(x.shape[1])]
    return np.stack(cols, axis=1)


def gaussian_derivatives(q: np.ndarray, h: float, sigma: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """qd, qdd (n, 2) offline: zero-phase Gaussian smoothing of q (``sigma`` samples) and central
    differences. On the excitation data this beats the forward-backward Levant differentiator (stiction
    at reversals makes the third derivative exceed any practical L), so it is the default for
    identification. The same smoother is applied to the measured torque (``excitation_run``)."""
    qd = np.gradient(gaussian_smooth(q, sigma), h, axis=0)
    return qd, np.gradient(qd, h, axis=0)


def smooth_derivatives(q: np.ndarray, h: float, L: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """qd, qdd (n, 2) from samples q (n, 2) with Levant's differentiator (homogeneous scheme), run forward
    and backward in time and averaged (the two lags cancel)."""
    from wamrt.estimation.differentiators import LevantDifferentiator

    n = q.shape[0]
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    for i in range(2):
        for direction in (1, -1):
            d = LevantDifferentiator(L[i], scheme="homogeneous")
            idx = range(n) if direction == 1 else range(n - 1, -1, -1)
            first = True
            for k in idx:
                y = float(q[k, i])
                if first:
                    d.reset(y)
                    first = False
                    z = (y, 0.0, 0.0)
                else:
                    z = d.update(y, h)
                qd[k, i] += 0.5 * direction * z[1]
                qdd[k, i] += 0.5 * z[2]
    return qd, qdd


STICK_SPEED = 0.02
"""rad/s: an estimated joint speed below this marks a stiction (or stick-to-slip transition) sample. While
a joint sticks its friction is a reaction torque anywhere in [-F_s, F_s], not a function of (q, qd, qdd):
no model can predict it. Such samples are left out of network training and reported separately."""


@dataclass
class ExcitationData:
    """One excitation run: samples at the control rate. q quantised encoder angles (rad), qd/qdd
    estimated offline from q (rad/s, rad/s^2), tau the measured (= applied) torque passed through the
    same zero-phase smoother as the derivative estimates (N m), tau_raw unfiltered; qd_true from the
    emulator (diagnostics only, never used for fitting or masks)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    qd_true: np.ndarray
    tau_raw: np.ndarray

    def trimmed(self, skip_s: float) -> ExcitationData:
        """Without the first and last ``skip_s`` seconds (differentiator transients)."""
        h = float(self.t[1] - self.t[0])
        k = round(skip_s / h)
        sl = slice(k, self.t.shape[0] - k)
        return ExcitationData(
            self.t[sl],
            self.q[sl],
            self.qd[sl],
            self.qdd[sl],
            self.tau[sl],
            self.qd_true[sl],
            self.tau_raw[sl],
        )

    def moving(self, stick_speed: float = STICK_SPEED) -> np.ndarray:
        """(n, 2) bool: the joint's estimated speed is at least ``stick_speed`` (rad/s)."""
        return np.asarray(np.abs(self.qd) >= stick_speed)


def excitation_run(
    st: ExcitationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> ExcitationData:
    """Track the excitation on the emulator in free space; return the recorded data."""
    from sim_backend.drivers import LockstepDriver, world_config
    from sim_backend.world import ArmWorld
    from wamrt.config import EmulatorSettings

    st = st or ExcitationSettings()
    ref = excitation_reference(st, seed)
    world = ArmWorld(world_config(EmulatorSettings(surface=False, seed=seed)))
    h = 1.0 / st.rate_hz
    drv = LockstepDriver(world, h)
    nominal = PlanarWamModel.from_params(DATASHEET_PARAMS)
    dp = DATASHEET_PARAMS

    def nominal_friction(v: Vec2) -> Vec2:
        return (
            dp.fv1 * v[0] + dp.fc1 * math.copysign(1.0, v[0]) * (v[0] != 0.0),
            dp.fv2 * v[1] + dp.fc2 * math.copysign(1.0, v[1]) * (v[1] != 0.0),
        )

    q0, _, _ = ref(0.0)
    world.reset(q0)
    meas = drv.measure()
    # The tracking loop's velocity: libbarrett's finite difference + first-order low-pass (the offline
    # identification data use the robust differentiator, below).
    alpha = 1.0 - math.exp(-st.velocity_cutoff * h)
    q_prev = meas.q
    n = round(st.duration * st.rate_hz)
    T = np.zeros(n)
    Q = np.zeros((n, 2))
    TAU = np.zeros((n, 2))
    QDT = np.zeros((n, 2))
    qd_est = (0.0, 0.0)
    try:
        for k in range(n):
            t = k * h
            q = meas.q
            if k > 0:
                fd = ((q[0] - q_prev[0]) / h, (q[1] - q_prev[1]) / h)
                qd_est = (qd_est[0] + alpha * (fd[0] - qd_est[0]), qd_est[1] + alpha * (fd[1] - qd_est[1]))
            q_prev = q
            qr, vr, ar = ref(t)
            pd = (
                st.kd[0] * (vr[0] - qd_est[0]) + st.kp[0] * (qr[0] - q[0]),
                st.kd[1] * (vr[1] - qd_est[1]) + st.kp[1] * (qr[1] - q[1]),
            )
            terms = compute_all_terms(nominal, q, qd_est)
            fr = terms.F if st.friction_feedforward == "estimate" else nominal_friction(vr)
            tau = (
                terms.M[0] * ar[0] + terms.M[1] * ar[1] + terms.Cqd[0] + terms.G[0] + fr[0] + pd[0],
                terms.M[2] * ar[0] + terms.M[3] * ar[1] + terms.Cqd[1] + terms.G[1] + fr[1] + pd[1],
            )
            T[k] = t
            Q[k] = q
            QDT[k] = world.qd
            meas = drv.apply(tau)
            TAU[k] = world.truth().tau_applied
            if progress is not None and (k % 500 == 0 or k == n - 1):
                progress(k + 1, n)
    finally:
        world.close()
    # Offline derivatives, and the same zero-phase low-pass on the measured torque ("parallel filtering"):
    # the PD's reaction to encoder quantisation puts torque above the smoother's band (~16 Hz) that moves
    # the arm at accelerations the smoothed q_dd cannot show; filtering both sides alike removes that
    # mismatch (0.07 N m RMS on joint 1) without touching the friction the model misses.
    if st.derivatives == "levant":
        qd, qdd = smooth_derivatives(Q, h, st.L)
        tau_f = TAU.copy()
    else:
        qd, qdd = gaussian_derivatives(Q, h, st.smoothing_samples)
        tau_f = gaussian_smooth(TAU, st.smoothing_samples)
    return ExcitationData(T, Q, qd, qdd, tau_f, QDT, TAU)


def rms_per_joint(residual: np.ndarray) -> list[float]:
    """RMS over samples of an (n, 2) residual, per joint (N m)."""
    return [float(v) for v in np.sqrt(np.mean(residual * residual, axis=0))]
