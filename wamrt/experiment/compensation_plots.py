"""The paper's Figs. 4-5 on the emulated arm: the measured torque of a held-out excitation run beside what
each model predicts (datasheet, identified, identified + network), per joint (``wamrt train --plots DIR``:
``fig04_torque_q1.png``, ``fig05_torque_q2.png``). Units: s, N m."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

FIGURES = ("fig04_torque_q1.png", "fig05_torque_q2.png")
"""File names, joint q1 (WAM J2) and q2 (WAM J4)."""
WINDOW_S = (10.0, 18.0)
"""The stretch of the held-out run shown, s: long enough for several reversals, short enough to read."""


def plot_compensation(
    out_dir: Path, t: np.ndarray, measured: np.ndarray, predictions: dict[str, np.ndarray]
) -> list[str]:
    """Write the two figures into ``out_dir``: ``measured`` (n, 2) N m against each named (n, 2)
    prediction over :data:`WINDOW_S` of the run's time ``t`` (s); the residual RMS of each over the whole
    run is in the legend. Returns the file names."""
    out_dir.mkdir(parents=True, exist_ok=True)
    sel = (t >= WINDOW_S[0]) & (t <= WINDOW_S[1])
    if not sel.any():
        sel = np.ones(t.shape, dtype=bool)
    names = []
    for j, name in enumerate(FIGURES):
        fig, (ax, ax_r) = plt.subplots(2, 1, figsize=(8.0, 5.6), sharex=True, height_ratios=(2, 1))
        ax.plot(t[sel], measured[sel, j], "k", lw=1.6, label="measured (commanded) torque")
        for label, pred in predictions.items():
            rms = float(np.sqrt(np.mean((measured[:, j] - pred[:, j]) ** 2)))
            ax.plot(t[sel], pred[sel, j], lw=1.0, label=f"{label} (residual RMS {rms:.3f} N m)")
            ax_r.plot(t[sel], measured[sel, j] - pred[sel, j], lw=0.8, label=label)
        ax.set_ylabel(f"tau q{j + 1} (N m)")
        ax.set_title(f"Held-out excitation run, joint q{j + 1}: measured torque and the models")
        ax.legend(fontsize=7, loc="upper right")
        ax.grid(alpha=0.3)
        ax_r.set_ylabel("residual (N m)")
        ax_r.set_xlabel("t (s)")
        ax_r.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out_dir / name, dpi=110)
        plt.close(fig)
        names.append(name)
    return names
