"""The excitation run of the identification: the emulator (lock-step, free space) tracks the excitation
reference of :mod:`wamrt.compensator.identification`, and the recorded data are what the least squares and
the network are fitted to. It lives here, with the other lock-step runs, because it drives the emulator:
the compensator package itself never imports it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim_backend.drivers import LockstepDriver, world_config
from sim_backend.world import ArmWorld
from wamrt.compensator.identification import (
    ExcitationData,
    ExcitationSettings,
    excitation_reference,
    gaussian_derivatives,
    gaussian_smooth,
    smooth_derivatives,
)
from wamrt.config import EmulatorSettings
from wamrt.model.dynamics import compute_all_terms
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS
from wamrt.settings import replace


def excitation_run(
    st: ExcitationSettings | None = None,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
    emulator: EmulatorSettings | None = None,
) -> ExcitationData:
    """Track the excitation on the emulator in free space (``emulator``'s plant, default the default
    plant; its surface is removed and its seed is ``seed``); return the recorded data."""
    st = st or ExcitationSettings()
    ref = excitation_reference(st, seed)
    em = replace(emulator or EmulatorSettings(), surface=False, seed=seed)
    world = ArmWorld(world_config(em))
    h = 1.0 / st.rate_hz
    drv = LockstepDriver(world, h, bus_timed=em.bus_timing)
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
            # The torque a real arm knows is the one it commanded: what the motors made of it (their
            # torque constants) is part of what the fit and the network must learn.
            TAU[k] = tau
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
        return ExcitationData(T, Q, qd, qdd, TAU.copy(), QDT, TAU)
    qd, qdd = gaussian_derivatives(Q, h, st.smoothing_samples)
    tau_f = gaussian_smooth(TAU, st.smoothing_samples)
    qd_dry = np.gradient(gaussian_smooth(Q, st.dry_smoothing_samples), h, axis=0)
    return ExcitationData(T, Q, qd, qdd, tau_f, QDT, TAU, qd_dry, st.smoothing_samples)
