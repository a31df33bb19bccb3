"""Figures of one run and of a comparison, regenerating the paper's Figs. 6-14 plus the baselines.

Single run (``plot_run``): fig06/fig07 force-estimation error x/z (main observer and shadow baselines),
fig08 Cartesian reference vs actual, fig09 joint reference (IK of the reference) vs actual, force_x and
impedance_error of the run's controller, velocity error (main observer vs finite difference), torque.
Comparison (``plot_compare``): fig10-fig13 force x and I_e for SMC and ID impedance, fig14 position-control
force growth, and explicit (sign) vs implicit switching. Units: s, N, m, rad, rad/s, N m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from wamrt.control.impedance import ImpedanceParams
from wamrt.experiment.metrics import arrays, impedance_errors
from wamrt.model.ik import damped_ik
from wamrt.model.model import PlanarWamModel

AXES = ("x", "z")


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def plot_run(
    out: Path,
    cols: dict[str, list[float]],
    shadow_cols: dict[str, dict[str, list[float]]],
    imp: ImpedanceParams,
    rate_hz: float,
    model: PlanarWamModel,
    metrics: dict[str, Any],
) -> dict[str, str]:
    """Write the single-run figures into ``out``; return {figure id: file name}."""
    a = arrays(cols)
    t = a["t"]
    name = f"{metrics.get('label', metrics['controller'])} / {metrics['observer']}"
    files: dict[str, str] = {}
    sh = {k: arrays(v) for k, v in shadow_cols.items()}
    t_c = metrics.get("first_contact_s")
    for i, (fig_id, ax_name) in enumerate((("fig06_force_error_x", "x"), ("fig07_force_error_z", "z"))):
        fig, ax = plt.subplots(figsize=(7, 3.2))
        j = i + 1
        ax.plot(t, a[f"f_hat_{j}"] - a[f"f_{j}"], lw=0.8, label=f"{metrics['observer']} (main)")
        for sname, s in sh.items():
            ax.plot(t, s[f"f_hat_{j}"] - a[f"f_{j}"], lw=0.8, alpha=0.8, label=sname)
        if t_c is not None:
            ax.axvline(t_c, color="k", ls=":", lw=0.8, label="first contact")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"F_hat - F, {ax_name} (N)")
        ax.set_title(f"Force estimation error {ax_name} ({name})")
        ax.legend(fontsize=7)
        files[fig_id] = _save(fig, out / f"{fig_id}.png")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i, ax_name in enumerate(AXES):
        j = i + 1
        axs[i].plot(t, a[f"ref_x_{j}"], "k--", lw=1.0, label="reference")
        axs[i].plot(t, a[f"x_{j}"], lw=0.9, label="actual")
        axs[i].set_ylabel(f"{ax_name} (m)")
    axs[0].axhline(0.08, color="tab:red", lw=0.6, ls=":", label="surface x = 0.08")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Cartesian reference and tool position ({name})")
    files["fig08_cartesian_reference"] = _save(fig, out / "fig08_cartesian_reference.png")
    # Joint reference: IK of the Cartesian reference, warm-started along the trajectory.
    qref = np.zeros((t.shape[0], 2))
    qk = (a["q_1"][0], a["q_2"][0])
    step = max(1, t.shape[0] // 1000)
    idx = np.arange(0, t.shape[0], step)
    for k in idx:
        qk, _ = damped_ik(model, (float(a["ref_x_1"][k]), float(a["ref_x_2"][k])), qk)
        qref[k] = qk
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i in range(2):
        axs[i].plot(t[idx], qref[idx, i], "k--", lw=1.0, label="reference (IK)")
        axs[i].plot(t, a[f"q_{i + 1}"], lw=0.9, label="actual")
        axs[i].set_ylabel(f"q{i + 1} (rad)")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Joint reference and joint angles ({name})")
    files["fig09_joint_reference"] = _save(fig, out / "fig09_joint_reference.png")
    ie, ie_est = impedance_errors(a, imp, 1.0 / rate_hz)
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(t, a["f_1"], lw=0.9, label="true F_x")
    ax.plot(t, a["f_hat_1"], lw=0.7, alpha=0.8, label="estimate")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("F_x (N)")
    ax.set_title(f"Contact force x ({name})")
    ax.legend(fontsize=7)
    files["force_x"] = _save(fig, out / "force_x.png")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i, ax_name in enumerate(AXES):
        axs[i].plot(t, ie[:, i], lw=0.8, label="ground truth")
        axs[i].plot(t, ie_est[:, i], lw=0.6, alpha=0.7, label="from estimates")
        axs[i].set_ylabel(f"I_e {ax_name} (N)")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Impedance error ({name})")
    files["impedance_error"] = _save(fig, out / "impedance_error.png")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i in range(2):
        j = i + 1
        axs[i].plot(t, a[f"qd_hat_{j}"] - a[f"qd_{j}"], lw=0.8, label=f"{metrics['observer']} (main)")
        for sname, s in sh.items():
            axs[i].plot(t, s[f"qd_hat_{j}"] - a[f"qd_{j}"], lw=0.6, alpha=0.7, label=sname)
        axs[i].set_ylabel(f"qd{j} error (rad/s)")
    axs[0].legend(fontsize=7)
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Velocity estimation error ({name})")
    files["velocity_error"] = _save(fig, out / "velocity_error.png")
    fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for i in range(2):
        axs[i].plot(t, a[f"tau_{i + 1}"], lw=0.7)
        axs[i].set_ylabel(f"tau{i + 1} (N m)")
    axs[1].set_xlabel("t (s)")
    axs[0].set_title(f"Joint torque ({name})")
    files["torque"] = _save(fig, out / "torque.png")
    return files


def plot_compare(
    out: Path, runs: dict[str, tuple[dict[str, list[float]], dict[str, Any]]], imp: ImpedanceParams
) -> dict[str, str]:
    """Comparison figures from {run label: (trace columns, metrics)}; return {figure id: file name}."""
    files: dict[str, str] = {}
    arr = {k: arrays(v[0]) for k, v in runs.items()}
    rate = {k: float(v[1]["rate_hz"]) for k, v in runs.items()}
    spec = (
        ("smc", "fig10_smc_force_x", "fig11_smc_impedance_error"),
        ("id", "fig12_id_force_x", "fig13_id_impedance_error"),
    )
    for label, f_force, f_ie in spec:
        if label not in arr:
            continue
        a = arr[label]
        fig, ax = plt.subplots(figsize=(7, 3.2))
        ax.plot(a["t"], a["f_1"], lw=0.9, label="true F_x")
        ax.plot(a["t"], a["f_hat_1"], lw=0.7, alpha=0.8, label="estimate")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("F_x (N)")
        ax.set_title(f"Contact force x, {label} impedance")
        ax.legend(fontsize=7)
        files[f_force] = _save(fig, out / f"{f_force}.png")
        ie, _ = impedance_errors(a, imp, 1.0 / rate[label])
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for i, ax_name in enumerate(AXES):
            axs[i].plot(a["t"], ie[:, i], lw=0.8)
            axs[i].set_ylabel(f"I_e {ax_name} (N)")
        axs[1].set_xlabel("t (s)")
        axs[0].set_title(f"Impedance error (ground truth), {label} impedance")
        files[f_ie] = _save(fig, out / f"{f_ie}.png")
    if "position" in arr:  # not in the paper pairing's comparison (SMC and ID only)
        fig, ax = plt.subplots(figsize=(7, 3.2))
        for label, a in arr.items():
            if label in ("smc", "id", "position"):
                ax.plot(a["t"], a["f_1"], lw=0.9, label=label)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("true F_x (N)")
        ax.set_title("Contact force x: position control vs impedance control")
        ax.legend(fontsize=7)
        files["fig14_position_force"] = _save(fig, out / "fig14_position_force.png")
    sw = [k for k in ("smc", "smc_sign", "smc_boundary") if k in arr]
    if len(sw) > 1:
        fig, axs = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
        for label in sw:
            a = arr[label]
            for i in range(2):
                axs[i].plot(a["t"], a[f"tau_{i + 1}"], lw=0.6, alpha=0.8, label=label)
        for i in range(2):
            axs[i].set_ylabel(f"tau{i + 1} (N m)")
        axs[0].legend(fontsize=7)
        axs[1].set_xlabel("t (s)")
        axs[0].set_title("Switching: implicit (smc) vs explicit sign / boundary layer")
        files["baseline_switching"] = _save(fig, out / "baseline_switching.png")
    return files
