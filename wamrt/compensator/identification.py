"""Least-squares identification of the planar WAM's base parameters (paper Sec. 3, Eq. 1).

Linear-in-parameters form tau = Y(q, qd, qdd) theta, theta = BASE_NAMES below:

    a, c       inertia: M11 = a + 2 b cos(q2 + delta) (+ rotor1 in a), M12 = c + b cos(q2 + delta),
               M22 = c + rotor2
    pc, ps     b cos(delta), b sin(delta), kg m^2
    A, B       shoulder gravity: g1a sin(q1 + beta1) + g1b sin(q1 + alpha1) = A sin q1 + B cos q1, N m
    C, D       forearm gravity: g2 sin(q1 + q2 + beta2) = C sin(q1 + q2) + D cos(q1 + q2), N m
    fv1, fc1, fv2, fc2   viscous (N m s/rad) and Coulomb (N m) friction
    rotor2     reflected rotor inertia of joint 2 beyond c, kg m^2

Stribeck-aware identification (``stribeck_least_squares``, the default of ``wamrt identify``): the dry
friction of joint i is F_c + (F_s - F_c) exp(-(qd/v_s)^2), linear in F_c and the excess F_s - F_c for a
fixed v_s, so theta is extended by the two excesses (``stribeck_regressor``) and v_s is found by a search
(log grid, coordinate-wise per joint, then golden-section refinement) around a linear least squares.
The excitation's torque is low-pass filtered (below), so the regressor is filtered alike ("parallel
filtering"): the dry-friction columns, nonlinear in qd, are evaluated at a lightly smoothed rate
(``ExcitationData.qd_dry``) and then passed through the torque's smoother, instead of being evaluated at the
heavily smoothed rate (which would widen and flatten the Stribeck peak: measured, v_s 0.06-0.07 and excess
0.22 N m instead of 0.05 and 0.32-0.37). ``predict_torque`` forms model predictions the same way.

Units: q rad, qd rad/s, qdd rad/s^2, tau N m. The base parameters define a ``PlanarWamModel`` exactly
(``base_model``: the derived constants are set directly, so kinematics, M, C, G and friction equal the
regression's); ``physical_params`` maps them back to a ``PlanarWamParams`` (masses from a prior set,
first moments and inertias from theta) for reporting and for consumers that need a parameter set.

Excitation (``wamrt.experiment.excitation``): in free space (surface disabled), a sum of sines per joint
inside the joint limits and around the paper's workspace (see ``ExcitationSettings`` for the design), tracked
by a stiff joint PD plus the datasheet model's inverse dynamics at the reference motion, using only the
quantised encoder readings. Offline q_d and q_dd: zero-phase Gaussian smoothing + central differences
(default; the measured torque gets the same smoother), or Levant's robust differentiator run forward and
backward in time (``derivatives = "levant"``). The control loop's compensator input comes from the online
observer instead; this offline smoother is for identification and training data only."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from wamrt.model.dynamics import compute_all_terms, coulomb_bound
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


@dataclass(frozen=True, slots=True)
class StribeckFit:
    """Identified Stribeck term per joint: excess F_s - F_c (N m, >= 0; 0 = no term) and v_s (rad/s)."""

    excess: tuple[float, float] = (0.0, 0.0)
    vs: tuple[float, float] = (0.0, 0.0)

    def fields(self, theta: np.ndarray) -> dict[str, float]:
        """The ``PlanarWamParams`` friction fields fs1, fs2, vs1, vs2 for base parameters theta."""
        t = dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True))
        out: dict[str, float] = {}
        for i, fc in ((0, t["fc1"]), (1, t["fc2"])):
            on = self.excess[i] > 0.0 and self.vs[i] > 0.0
            out[f"fs{i + 1}"] = fc + self.excess[i] if on else 0.0
            out[f"vs{i + 1}"] = self.vs[i] if on else 0.0
        return out


NO_STRIBECK = StribeckFit()


def _with_drive(p: PlanarWamParams, t: dict[str, float], sf: dict[str, float]) -> PlanarWamParams:
    """``p`` with the joints' friction and rotor inertia from the base parameters ``t`` and
    :meth:`StribeckFit.fields` (the rotor inertia of joint 1 is folded into ``a``)."""
    return dataclasses.replace(
        p,
        fv1=t["fv1"],
        fc1=t["fc1"],
        fv2=t["fv2"],
        fc2=t["fc2"],
        rotor1=0.0,
        rotor2=t["rotor2"],
        fs1=sf["fs1"],
        fs2=sf["fs2"],
        vs1=sf["vs1"],
        vs2=sf["vs2"],
    )


def physical_params(
    theta: np.ndarray,
    prior: PlanarWamParams = DATASHEET_PARAMS,
    name: str = "identified",
    stribeck: StribeckFit = NO_STRIBECK,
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
    inertial = dataclasses.replace(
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
    )
    return _with_drive(inertial, t, stribeck.fields(theta))


def base_model(
    theta: np.ndarray, params: PlanarWamParams | None = None, stribeck: StribeckFit = NO_STRIBECK
) -> PlanarWamModel:
    """A ``PlanarWamModel`` whose dynamics equal Y theta exactly (g1b = 0, the shoulder gravity carried by
    g1a and beta1). ``params`` supplies geometry and is stored for reference (default: physical_params)."""
    t = dict(zip(BASE_NAMES, (float(v) for v in theta), strict=True))
    p = params or physical_params(theta, stribeck=stribeck)
    p = _with_drive(p, t, stribeck.fields(theta))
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


def model_torque(
    model: PlanarWamModel, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, friction: bool = True
) -> np.ndarray:
    """Inverse dynamics (n, 2), N m, of a model on sample arrays (free space); ``friction=False`` leaves
    the whole friction term out."""
    out = np.zeros_like(q)
    for k in range(q.shape[0]):
        qk = (float(q[k, 0]), float(q[k, 1]))
        vk = (float(qd[k, 0]), float(qd[k, 1]))
        t = compute_all_terms(model, qk, vk)
        a0, a1 = float(qdd[k, 0]), float(qdd[k, 1])
        f0, f1 = t.F if friction else (0.0, 0.0)
        out[k, 0] = t.M[0] * a0 + t.M[1] * a1 + t.Cqd[0] + t.G[0] + f0
        out[k, 1] = t.M[2] * a0 + t.M[3] * a1 + t.Cqd[1] + t.G[1] + f1
    return out


def dry_friction(model: PlanarWamModel, v: np.ndarray) -> np.ndarray:
    """The model's dry friction F_dry(v) sgn(v) (n, 2), N m (Coulomb or Stribeck; no viscous part)."""
    out = np.zeros_like(v)
    for i in range(2):
        out[:, i] = [
            coulomb_bound(model, i, float(x)) * (1.0 if x > 0 else (-1.0 if x < 0 else 0.0)) for x in v[:, i]
        ]
    return out


def predict_torque(model: PlanarWamModel, data: ExcitationData) -> np.ndarray:
    """A model's torque prediction (n, 2), N m, on excitation data, filtered like the measured ``tau``:
    rigid body and viscous friction at the smoothed (q, qd, qdd); dry friction evaluated at the lightly
    smoothed rate ``qd_dry`` and passed through the torque's smoother (parallel filtering, module doc).
    Without ``qd_dry`` (Levant derivatives, unfiltered torque) the plain ``model_torque``."""
    if data.qd_dry is None:
        return model_torque(model, data.q, data.qd, data.qdd)
    p = model.params
    rb = model_torque(model, data.q, data.qd, data.qdd, friction=False)
    visc = data.qd * np.array([p.fv1, p.fv2])
    dry = dry_friction(model, data.qd_dry)
    if data.smoothing > 0:
        dry = gaussian_smooth(dry, data.smoothing)
    return rb + visc + dry


def _row_weights(qd: np.ndarray, tau: np.ndarray, min_speed: float) -> np.ndarray:
    w = np.ones(2 * qd.shape[0])
    s = np.sqrt(np.mean(tau * tau, axis=0))
    w[0::2] = (np.abs(qd[:, 0]) >= min_speed) / max(s[0], 1e-9)
    w[1::2] = (np.abs(qd[:, 1]) >= min_speed) / max(s[1], 1e-9)
    return w


def stribeck_regressor(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    vs: tuple[float, float],
    qd_dry: np.ndarray | None = None,
    smoothing: int = 0,
) -> np.ndarray:
    """Y (2 n, 15): ``regressor``'s 13 columns plus the Stribeck excess columns sgn(v) exp(-(v/v_s)^2) of
    joints 1 and 2 (for excess1, excess2 = F_s - F_c). The dry-friction columns (Coulomb sgn(v) and the
    Stribeck ones) are evaluated at ``qd_dry`` (default qd) and smoothed by ``gaussian_smooth`` with
    ``smoothing`` samples if > 0 (parallel filtering of the torque's smoother)."""
    Y = regressor(q, qd, qdd)
    v = qd if qd_dry is None else qd_dry
    sg = np.sign(v)
    st = sg * np.exp(-((v / np.asarray(vs, dtype=float)) ** 2))
    if smoothing > 0:
        sg = gaussian_smooth(sg, smoothing)
        st = gaussian_smooth(st, smoothing)
    Y[0::2, 9] = sg[:, 0]
    Y[1::2, 11] = sg[:, 1]
    S = np.zeros((Y.shape[0], 2))
    S[0::2, 0] = st[:, 0]
    S[1::2, 1] = st[:, 1]
    return np.hstack([Y, S])


VS_GRID = tuple(float(v) for v in np.geomspace(0.01, 0.5, 29))
"""Candidate Stribeck velocities of the search, rad/s (log-spaced, 15 % apart)."""


def stribeck_least_squares(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    tau: np.ndarray,
    qd_dry: np.ndarray | None = None,
    smoothing: int = 0,
    min_speed: float = 0.02,
    vs_grid: tuple[float, ...] = VS_GRID,
    sweeps: int = 2,
) -> tuple[np.ndarray, StribeckFit, float]:
    """Base parameters theta (13), the Stribeck term and cond(Y): minimise the weighted residual of
    ``stribeck_regressor`` (joint rows scaled to equal RMS, rows slower than ``min_speed`` rad/s left out:
    a stuck joint's friction is a reaction torque, no function of the state) over the linear parameters
    for each candidate v_s (variable projection). v_s per joint: coordinate-wise search on ``vs_grid``
    (``sweeps`` passes), then golden-section refinement inside the best grid cell. A negative excess (no
    Stribeck peak in the data) is reported as no Stribeck term and theta refitted without it."""
    y = tau.reshape(-1)
    w = _row_weights(qd, tau, min_speed)
    yw = y * w
    # Columns that do not depend on v_s, computed once; the two Stribeck columns per candidate.
    base = stribeck_regressor(q, qd, qdd, (1.0, 1.0), qd_dry, smoothing)[:, :13] * w[:, None]
    v = qd if qd_dry is None else qd_dry

    def columns(vs: tuple[float, float]) -> np.ndarray:
        sg = np.sign(v)
        st = sg * np.exp(-((v / np.asarray(vs, dtype=float)) ** 2))
        if smoothing > 0:
            st = gaussian_smooth(st, smoothing)
        S = np.zeros((base.shape[0], 2))
        S[0::2, 0] = st[:, 0]
        S[1::2, 1] = st[:, 1]
        return S * w[:, None]

    def solve(vs: tuple[float, float]) -> tuple[np.ndarray, float]:
        Yw = np.hstack([base, columns(vs)])
        th, *_ = np.linalg.lstsq(Yw, yw, rcond=None)
        r = Yw @ th - yw
        return th, float(r @ r)

    vs = (0.05, 0.05)
    grid = list(vs_grid)
    for _ in range(sweeps):
        for i in (0, 1):
            costs = []
            for g in grid:
                cand = (g, vs[1]) if i == 0 else (vs[0], g)
                costs.append(solve(cand)[1])
            k = int(np.argmin(costs))
            vs = (grid[k], vs[1]) if i == 0 else (vs[0], grid[k])
    # Golden-section refinement per joint inside the neighbouring grid points (log scale).
    ratio = grid[1] / grid[0]
    gr = (math.sqrt(5.0) - 1.0) / 2.0
    for i in (0, 1):
        lo, hi = math.log(vs[i] / ratio), math.log(vs[i] * ratio)

        def cost(x: float, i: int = i, cur: tuple[float, float] = vs) -> float:
            cand = (math.exp(x), cur[1]) if i == 0 else (cur[0], math.exp(x))
            return solve(cand)[1]

        a, b = hi - gr * (hi - lo), lo + gr * (hi - lo)
        fa, fb = cost(a), cost(b)
        for _ in range(20):
            if fa < fb:
                hi, b, fb = b, a, fa
                a = hi - gr * (hi - lo)
                fa = cost(a)
            else:
                lo, a, fa = a, b, fb
                b = lo + gr * (hi - lo)
                fb = cost(b)
        x = 0.5 * (lo + hi)
        vs = (math.exp(x), vs[1]) if i == 0 else (vs[0], math.exp(x))
    th, _ = solve(vs)
    excess = (float(th[13]), float(th[14]))
    if min(excess) <= 0.0:
        keep = [i for i in (0, 1) if excess[i] > 0.0]
        cols = [base] + [columns(vs)[:, [i]] for i in keep]
        Yw = np.hstack(cols)
        sol, *_ = np.linalg.lstsq(Yw, yw, rcond=None)
        th = np.zeros(15)
        th[:13] = sol[:13]
        for j, i in enumerate(keep):
            th[13 + i] = sol[13 + j]
        excess = (max(float(th[13]), 0.0), max(float(th[14]), 0.0))
    Yw = np.hstack([base, columns(vs)])
    fit = StribeckFit(excess, (vs[0] if excess[0] > 0 else 0.0, vs[1] if excess[1] > 0 else 0.0))
    return th[:13], fit, float(np.linalg.cond(Yw))


def least_squares(
    q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, tau: np.ndarray, min_speed: float = 0.15
) -> tuple[np.ndarray, float]:
    """theta minimising |Y theta - tau| (joint rows scaled to equal RMS) and cond(Y).

    Rows of a joint slower than ``min_speed`` (rad/s) are left out: near velocity reversals stiction and the
    Stribeck peak, which the Coulomb + viscous model cannot represent, would bias the inertial parameters
    (their torque is 0.2-0.7 N m here, the Stribeck excess 0.3-0.4 N m)."""
    Y = regressor(q, qd, qdd)
    y = tau.reshape(-1)
    w = _row_weights(qd, tau, min_speed)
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
    dry_smoothing_samples: int = 2
    """Standard deviation of the light smoother of q behind ``ExcitationData.qd_dry``, samples (4 ms):
    enough to keep encoder quantisation (0.007 rad/s RMS velocity noise at 500 Hz) well below v_s."""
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
    emulator (diagnostics only, never used for fitting or masks). qd_dry: the rate from a light smoother
    (rad/s), where the dry-friction columns are evaluated before the torque's smoother (``smoothing``
    samples) is applied to them; None when the torque is not filtered (``derivatives = "levant"``)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    qd_true: np.ndarray
    tau_raw: np.ndarray
    qd_dry: np.ndarray | None = None
    smoothing: int = 0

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
            None if self.qd_dry is None else self.qd_dry[sl],
            self.smoothing,
        )

    def moving(self, stick_speed: float = STICK_SPEED) -> np.ndarray:
        """(n, 2) bool: the joint's estimated speed is at least ``stick_speed`` (rad/s)."""
        return np.asarray(np.abs(self.qd) >= stick_speed)


def rms_per_joint(residual: np.ndarray) -> list[float]:
    """RMS over samples of an (n, 2) residual, per joint (N m)."""
    return [float(v) for v in np.sqrt(np.mean(residual * residual, axis=0))]
