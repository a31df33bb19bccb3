"""Experiment metrics from a recorded trace (numpy, after the loop). Keys follow docs/telemetry.md,
"Experiment outputs"; every 2-list is over world (x, z), or over joints (q1, q2) where named.

Ground-truth tool acceleration is the central difference of the true tool velocity (the emulator's joint
rates are exact); the estimated one is the central difference of J(q) qd_hat.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from wamrt.control.impedance import ImpedanceParams

FORCE_SETTLE_S = 0.2
"""Force-estimate error is measured from this long after first contact, s."""
FREE_PHASE_END_S = 1.8
"""Free-space tracking error is measured before this time, s."""
CONTACT_THRESHOLD_N = 1e-6
"""A true contact force above this norm (N) counts as contact."""
FIRST_CONTACT_WINDOW_S = 0.5
"""The initial phase of contact: I_e is also given over this long from first contact, s."""


def arrays(cols: dict[str, list[float]]) -> dict[str, np.ndarray]:
    return {k: np.asarray(v, dtype=float) for k, v in cols.items()}


def _pair(a: dict[str, np.ndarray], name: str) -> np.ndarray:
    """(n, 2) array of columns name_1, name_2."""
    return np.stack([a[f"{name}_1"], a[f"{name}_2"]], axis=1)


def _rms(v: np.ndarray, mask: np.ndarray | None = None) -> list[float]:
    if mask is not None:
        v = v[mask]
    if v.shape[0] == 0:
        return [float("nan"), float("nan")]
    return [float(x) for x in np.sqrt(np.mean(v * v, axis=0))]


def impedance_errors(
    a: dict[str, np.ndarray], imp: ImpedanceParams, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """I_e (n, 2) from ground truth and from the controller's estimates, N (Eq. 23)."""
    Md = np.array(imp.M_d).reshape(2, 2)
    Bd = np.array(imp.B_d).reshape(2, 2)
    Kd = np.array(imp.K_d).reshape(2, 2)
    x, xd, f = _pair(a, "x"), _pair(a, "xd"), _pair(a, "f")
    rx, rxd, rxdd = _pair(a, "ref_x"), _pair(a, "ref_xd"), _pair(a, "ref_xdd")
    xh_d, fh = _pair(a, "xhat_d"), _pair(a, "f_hat")
    # The controllers' position: FK of the measured q (traces from before the xm column: the true x).
    xm = _pair(a, "xm") if "xm_1" in a else x
    if xd.shape[0] >= 3:
        xdd = np.gradient(xd, dt, axis=0)
        xhdd = np.gradient(xh_d, dt, axis=0)
    else:
        xdd = np.zeros_like(xd)
        xhdd = np.zeros_like(xd)
    ie = (xdd - rxdd) @ Md.T + (xd - rxd) @ Bd.T + (x - rx) @ Kd.T - f
    ie_est = (xhdd - rxdd) @ Md.T + (xh_d - rxd) @ Bd.T + (xm - rx) @ Kd.T - fh
    return ie, ie_est


def impedance_error_terms(a: dict[str, np.ndarray], imp: ImpedanceParams, dt: float) -> dict[str, np.ndarray]:
    """The four terms of the ground-truth I_e (each (n, 2), N): inertia M_d (X_dd - X_dd_d), damping
    B_d (X_d - X_d_d), stiffness K_d (X - X_d) and -F_ext; their sum is ``impedance_errors(...)[0]``."""
    Md = np.array(imp.M_d).reshape(2, 2)
    Bd = np.array(imp.B_d).reshape(2, 2)
    Kd = np.array(imp.K_d).reshape(2, 2)
    x, xd, f = _pair(a, "x"), _pair(a, "xd"), _pair(a, "f")
    rx, rxd, rxdd = _pair(a, "ref_x"), _pair(a, "ref_xd"), _pair(a, "ref_xdd")
    xdd = np.gradient(xd, dt, axis=0) if xd.shape[0] >= 3 else np.zeros_like(xd)
    return {
        "inertia": (xdd - rxdd) @ Md.T,
        "damping": (xd - rxd) @ Bd.T,
        "stiffness": (x - rx) @ Kd.T,
        "force": -f,
    }


def first_contact_time(a: dict[str, np.ndarray]) -> float | None:
    """Time (s) of the first sample with a true contact force, or None."""
    fn = np.hypot(a["f_1"], a["f_2"])
    idx = np.flatnonzero(fn > CONTACT_THRESHOLD_N)
    return float(a["t"][idx[0]]) if idx.size else None


def observer_errors(
    a: dict[str, np.ndarray], qd_hat: np.ndarray, f_hat: np.ndarray, t_contact: float | None
) -> tuple[list[float], list[float]]:
    """(force_estimate_rms_error over world x-z from 0.2 s after contact, velocity_estimate_rms_error per
    joint over the whole run)."""
    t = a["t"]
    f = _pair(a, "f")
    qd = _pair(a, "qd")
    if t_contact is None:
        f_err = [float("nan"), float("nan")]
    else:
        f_err = _rms(f_hat - f, t >= t_contact + FORCE_SETTLE_S)
    return f_err, _rms(qd_hat - qd)


def force_yardsticks(
    f: np.ndarray, f_err: list[float], t: np.ndarray, t_contact: float | None
) -> dict[str, Any]:
    """The force-estimate error against the contact force it estimates, over the settled contact (from
    FORCE_SETTLE_S after the first contact, the window of ``f_err``): ``force_rms_settled`` per world axis
    (N), ``force_estimate_rms_error_pct_of_axis_force`` = 100 x error / that axis's RMS force, the steady
    normal force ``force_normal_steady`` = the median of |f_x| there (N; the surface's normal is x) and
    ``force_estimate_rms_error_pct_of_normal_force`` = 100 x error / it, per axis. None without contact."""
    keys = (
        "force_rms_settled",
        "force_estimate_rms_error_pct_of_axis_force",
        "force_normal_steady",
        "force_estimate_rms_error_pct_of_normal_force",
    )
    if t_contact is None:
        return dict.fromkeys(keys)
    settled = t >= t_contact + FORCE_SETTLE_S
    if not settled.any():
        return dict.fromkeys(keys)
    rms = _rms(f, settled)
    normal = float(np.median(np.abs(f[settled, 0])))
    return {
        "force_rms_settled": rms,
        "force_estimate_rms_error_pct_of_axis_force": [
            100.0 * e / r if r > 0.0 else None for e, r in zip(f_err, rms, strict=True)
        ],
        "force_normal_steady": normal,
        "force_estimate_rms_error_pct_of_normal_force": [100.0 * e / normal for e in f_err]
        if normal > 0.0
        else None,
    }


def compute_metrics(
    cols: dict[str, list[float]],
    shadow_cols: dict[str, dict[str, list[float]]],
    imp: ImpedanceParams,
    rate_hz: float,
    t_contact_phase: float,
) -> dict[str, Any]:
    """The metric values of one run (the caller adds the run's identity: controller, scenario, timing)."""
    a = arrays(cols)
    dt = 1.0 / rate_hz
    t = a["t"]
    contact = t >= t_contact_phase
    ie, ie_est = impedance_errors(a, imp, dt)
    f = _pair(a, "f")
    tau = _pair(a, "tau")
    t_c = first_contact_time(a)
    f_err, v_err = observer_errors(a, _pair(a, "qd_hat"), _pair(a, "f_hat"), t_c)
    free = t < FREE_PHASE_END_S
    pos_err = _pair(a, "x") - _pair(a, "ref_x")
    dtau = np.abs(np.diff(tau, axis=0)) if tau.shape[0] > 1 else np.zeros((1, 2))
    fpeak = [float(v) for v in np.max(np.abs(f[contact]), axis=0)] if contact.any() else [0.0, 0.0]
    first = np.zeros_like(t, dtype=bool) if t_c is None else (t >= t_c) & (t < t_c + FIRST_CONTACT_WINDOW_S)
    qd_true = _pair(a, "qd")
    q_true = _pair(a, "q")
    out: dict[str, Any] = {
        "impedance_error_rms": _rms(ie, contact),
        # The initial phase: before the contact phase (free motion, t < t_contact_phase), and the first
        # FIRST_CONTACT_WINDOW_S of contact (the impact and its settling).
        "impedance_error_rms_initial": _rms(ie, ~contact),
        "impedance_error_rms_first_contact": _rms(ie, first),
        "impedance_error_rms_est": _rms(ie_est, contact),
        "force_peak": fpeak,
        "force_rms": _rms(f, contact),
        "force_estimate_rms_error": f_err,
        "velocity_estimate_rms_error": v_err,
        "position_error_rms_free": _rms(pos_err, free),
        "chattering_index": [float(v) for v in np.mean(dtau, axis=0)],
        "torque_rms": _rms(tau),
        # extras
        "impedance_error_terms_rms": {
            k: _rms(v, contact) for k, v in impedance_error_terms(a, imp, dt).items()
        },
        "first_contact_s": t_c,
        "joint_speed_max": [float(v) for v in np.max(np.abs(qd_true), axis=0)] if t.shape[0] else [0.0, 0.0],
        "joint_range": [[float(q_true[:, i].min()), float(q_true[:, i].max())] for i in range(2)]
        if t.shape[0]
        else [[0.0, 0.0], [0.0, 0.0]],
        "torque_peak": [float(v) for v in np.max(np.abs(tau), axis=0)] if t.shape[0] else [0.0, 0.0],
        "force_peak_norm": float(np.max(np.hypot(f[:, 0], f[:, 1]))) if f.shape[0] else 0.0,
        "penetration_max_m": float(np.max(a["penetration"])) if t.shape[0] else 0.0,
        "compute_us": {
            "p50": float(np.percentile(a["compute_us"], 50)),
            "p99": float(np.percentile(a["compute_us"], 99)),
            "max": float(np.max(a["compute_us"])),
        },
    }
    out["force_estimate_rms_error_pct_of_peak"] = (
        [100.0 * e / out["force_peak_norm"] for e in f_err] if out["force_peak_norm"] > 0 else None
    )
    out.update(force_yardsticks(f, f_err, t, t_c))
    baselines: dict[str, Any] = {}
    for name, sc in shadow_cols.items():
        s = arrays(sc)
        bf, bv = observer_errors(a, _pair(s, "qd_hat"), _pair(s, "f_hat"), t_c)
        baselines[name] = {"force_estimate_rms_error": bf, "velocity_estimate_rms_error": bv}
    out["observer_baselines"] = baselines
    return out
