"""The figures ``wamrt fidelity`` compares between a real-time run and the lock-step run of the same scenario.

Both runs are reduced to the same table of cycles, each the daemon's ``state`` sample of one cycle paired
with the emulator's ground truth at that cycle's position read (``FidelityTrace``), and every figure comes
from ``fidelity_metrics`` on that table: nothing is computed differently for the two runs.

Frames and units: world x-z (m, m/s, m/s^2, N); joints q1, q2 (rad, rad/s). Time t: s since the arm was
activated. Contact: the true contact force's norm above ``CONTACT_N``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from wamrt.model.kinematics import jacobian
from wamrt.model.model import PlanarWamModel

CONTACT_N = 1e-6
"""A true contact force above this norm (N) counts as contact (as the experiment's metrics)."""
SETTLE_S = 0.2
"""The force estimate is judged from this long after a contact begins; free space is this far from any
contact (the estimate's settling after the contact begins or ends), s."""
STALL_RELEASES = 10
"""A fault after at least this many releases skipped by the daemon's loop just before it (``missed_before``)
follows a stall of the daemon: at 500 Hz, 20 ms in which the machine did not run it."""
MACHINE_STALL_MS = 20.0
"""A fault with a stall of the machine this long just before it (``stall_before_ms``, the live run's stall
monitor) follows that stall."""
IRREGULAR_WINDOW_S = 0.05
"""A cycle within this long after an incomplete or late cycle counts as following one, s."""

COLUMNS = (
    "t",  # s since activation
    "q_1", "q_2", "qd_1", "qd_2",  # true joint angles and rates
    "x_1", "x_2", "xd_1", "xd_2", "xdd_1", "xdd_2",  # true tool point and its derivatives
    "f_1", "f_2",  # true contact force on the tool
    "qd_hat_1", "qd_hat_2", "f_hat_1", "f_hat_2",  # the observer's estimates
    "ref_x_1", "ref_x_2", "ref_xd_1", "ref_xd_2", "ref_xdd_1", "ref_xdd_2",  # the reference
    "i_e_hat_1", "i_e_hat_2",  # the daemon's own I_e from its estimates
    "since_irregular",  # s since the last incomplete or late cycle (inf: none yet)
)  # fmt: skip


Impedance = tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]
"""(M_d, B_d, K_d), each row-major 2x2 (kg, N s/m, N/m)."""


@dataclass
class FidelityTrace:
    """Paired cycles of one run plus the run's counters."""

    cols: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k in COLUMNS})
    impedance: list[tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]] = field(
        default_factory=list
    )
    """Effective (M_d, B_d, K_d) of each cycle, row-major 2x2."""
    counters: dict[str, float] = field(default_factory=dict)
    """cycles, incomplete_cycles, late_cycles, overruns; unpaired (state samples without truth)."""
    events: list[dict[str, Any]] = field(default_factory=list)
    """Changes of mode, fault and phase over the run (t: s since activation)."""

    def add(
        self, row: dict[str, float], imp: tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]
    ) -> None:
        for k in COLUMNS:
            self.cols[k].append(float(row[k]))
        self.impedance.append(imp)

    def __len__(self) -> int:
        return len(self.cols["t"])


def _pair(a: dict[str, np.ndarray], name: str) -> np.ndarray:
    return np.stack([a[f"{name}_1"], a[f"{name}_2"]], axis=1)


def _rms(v: np.ndarray, mask: np.ndarray) -> list[float]:
    v = v[mask]
    if v.shape[0] == 0:
        return [math.nan, math.nan]
    return [float(x) for x in np.sqrt(np.mean(v * v, axis=0))]


def _near(mask: np.ndarray, t: np.ndarray, width: float) -> np.ndarray:
    """Samples within ``width`` s of a sample where ``mask`` holds."""
    idx = np.flatnonzero(mask)
    if idx.size == 0:
        return np.zeros_like(mask)
    ts = t[idx]
    pos = np.searchsorted(ts, t)
    before = np.abs(t - ts[np.clip(pos - 1, 0, ts.size - 1)])
    after = np.abs(ts[np.clip(pos, 0, ts.size - 1)] - t)
    return np.minimum(before, after) <= width


def contact_masks(t: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(settled contact: in contact and SETTLE_S after the contact began; free space: no contact within
    SETTLE_S either side)."""
    contact = np.hypot(f[:, 0], f[:, 1]) > CONTACT_N
    settled = np.zeros_like(contact)
    start = -math.inf
    for i in range(contact.size):
        if contact[i] and (i == 0 or not contact[i - 1]):
            start = t[i]
        settled[i] = contact[i] and t[i] - start >= SETTLE_S
    free = ~_near(contact, t, SETTLE_S)
    return settled, free


def impedance_error_truth(trace: FidelityTrace) -> np.ndarray:
    """(n, 2) I_e from ground truth of every cycle, N (world x, z): M_d (xdd - xdd_d) + B_d (xd - xd_d)
    + K_d (x - x_d) - F with the cycle's effective impedance and the true tool motion and force."""
    a = {k: np.asarray(v, dtype=float) for k, v in trace.cols.items()}
    n = a["t"].size
    x, xd, xdd = _pair(a, "x"), _pair(a, "xd"), _pair(a, "xdd")
    rx, rxd, rxdd = _pair(a, "ref_x"), _pair(a, "ref_xd"), _pair(a, "ref_xdd")
    md = np.array([m for m, _, _ in trace.impedance]).reshape(n, 2, 2)
    bd = np.array([b for _, b, _ in trace.impedance]).reshape(n, 2, 2)
    kd = np.array([k for _, _, k in trace.impedance]).reshape(n, 2, 2)
    return (
        np.einsum("nij,nj->ni", md, xdd - rxdd)
        + np.einsum("nij,nj->ni", bd, xd - rxd)
        + np.einsum("nij,nj->ni", kd, x - rx)
        - _pair(a, "f")
    )


def fidelity_metrics(trace: FidelityTrace, model: PlanarWamModel) -> dict[str, Any]:
    """The figures of one run (see ``wamrt fidelity``); 2-lists over (x, z) or (q1, q2)."""
    a = {k: np.asarray(v, dtype=float) for k, v in trace.cols.items()}
    n = a["t"].size
    out: dict[str, Any] = {"samples": int(n), **trace.counters}
    faults = [e for e in trace.events if e.get("mode") == "fault"]

    def after_stall(e: dict[str, Any]) -> bool:
        return (
            float(e.get("missed_before", 0.0)) >= STALL_RELEASES
            or float(e.get("stall_before_ms", 0.0)) >= MACHINE_STALL_MS
        )

    def why(e: dict[str, Any]) -> str:
        parts = []
        if e.get("missed_before"):
            parts.append(f"after {e['missed_before']:.0f} skipped releases")
        if e.get("stall_before_ms"):
            parts.append(f"a {e['stall_before_ms']:.0f} ms stall of the machine")
        return f" ({', '.join(parts)})" if parts else ""

    # When the approach ended (its length follows from the pose at activation): a run that starts late
    # or from another pose shows here.
    out["paper_start_s"] = next((float(e["t"]) for e in trace.events if e.get("phase") == "paper"), math.nan)
    out["faults"] = [f"{e['t']:.2f} s: {e['fault']}{why(e)}" for e in faults]
    out["faults_unexplained"] = [f"{e['t']:.2f} s: {e['fault']}" for e in faults if not after_stall(e)]
    if n == 0:
        return out
    t = a["t"]
    f, fh = _pair(a, "f"), _pair(a, "f_hat")
    contact, free = contact_masks(t, f)
    rxd = _pair(a, "ref_xd")
    ie = impedance_error_truth(trace)
    qd, qdh = _pair(a, "qd"), _pair(a, "qd_hat")
    # The reference's joint rates at the true pose, for the free-space jolt figure.
    q = _pair(a, "q")
    qd_ref = np.zeros_like(qd)
    for i in range(n):
        J = np.array(jacobian(model, (float(q[i, 0]), float(q[i, 1])))).reshape(2, 2)
        if abs(np.linalg.det(J)) > 1e-6:
            qd_ref[i] = np.linalg.solve(J, rxd[i])
    excess = np.abs(qd) - np.abs(qd_ref)
    after = a["since_irregular"] <= IRREGULAR_WINDOW_S
    out.update(
        {
            "contact_s": float(np.sum(np.hypot(f[:, 0], f[:, 1]) > CONTACT_N) * _period(t)),
            "force_error_contact_rms": _rms(fh - f, contact),
            "impedance_error_truth_contact_rms": _rms(ie, contact),
            "impedance_error_est_contact_rms": _rms(_pair(a, "i_e_hat"), contact),
            "velocity_error_rms": _rms(qdh - qd, np.ones(n, dtype=bool)),
            "free_force_rms": _rms(fh, free),
            "free_force_max": [float(v) for v in np.max(np.abs(fh[free]), axis=0)]
            if free.any()
            else [0.0, 0.0],
            "free_speed_excess_max": [float(v) for v in np.max(excess[free], axis=0)]
            if free.any()
            else [0.0, 0.0],
            "contact_force_peak": float(np.max(np.hypot(f[:, 0], f[:, 1]))),
            "force_error_after_irregular_rms": _rms(fh - f, contact & after),
            "force_error_regular_rms": _rms(fh - f, contact & ~after),
            "velocity_error_regular_rms": _rms(qdh - qd, ~after),
            "free_force_regular_rms": _rms(fh, free & ~after),
            "samples_after_irregular": int(np.sum(contact & after)),
        }
    )
    return out


def _max(v: np.ndarray, mask: np.ndarray) -> list[float]:
    return [float(x) for x in np.max(v[mask], axis=0)] if mask.any() else [0.0, 0.0]


def _period(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if t.size > 1 else 0.0


RATIO_KEYS: Sequence[str] = (
    "force_error_contact_rms",
    "impedance_error_truth_contact_rms",
    "impedance_error_est_contact_rms",
    "velocity_error_rms",
    "free_force_rms",
    "free_speed_excess_max",
    "contact_force_peak",
)
"""Figures printed with a live / lock-step ratio."""
