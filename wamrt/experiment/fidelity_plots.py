"""The figure ``wamrt fidelity --out DIR`` draws beside its numbers (``DIR/fidelity.png``): the live run
against the lock-step run of the same scenario, over time (s since activation), along world x and z:
the true contact force, the observer's force estimate and I_e from ground truth (N).

It takes the two runs' ``FidelityTrace``s, whatever produced them.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from wamrt.experiment.fidelity_metrics import FidelityTrace, impedance_error_truth
from wamrt.experiment.plots import AXES

RUN_STYLE = (("live", "tab:blue", 0.9), ("lock-step", "tab:orange", 0.8))
"""(label, colour, line width) of the live and the lock-step run."""
ROWS = (("true contact force", "F"), ("estimated force", "F_hat"), ("I_e from ground truth", "I_e"))
"""(title, symbol) of the figure's rows."""


def _series(trace: FidelityTrace) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """t (s) and the rows' (n, 2) arrays (N) of a run."""
    c = {k: np.asarray(v, dtype=float) for k, v in trace.cols.items()}
    f = np.stack([c["f_1"], c["f_2"]], axis=1)
    fh = np.stack([c["f_hat_1"], c["f_hat_2"]], axis=1)
    ie = impedance_error_truth(trace) if len(trace) else np.zeros((0, 2))
    return c["t"], (f, fh, ie)


def plot_fidelity(path: Path, live: FidelityTrace, lockstep: FidelityTrace) -> Path:
    """Write the live / lock-step figure to ``path`` (PNG); return ``path``."""
    runs = [(style, *_series(tr), tr) for style, tr in zip(RUN_STYLE, (live, lockstep), strict=True)]
    fig, axs = plt.subplots(len(ROWS), 2, figsize=(12, 8), sharex=True)
    for row, (title, sym) in enumerate(ROWS):
        for col, ax_name in enumerate(AXES):
            ax = axs[row, col]
            for (label, colour, width), t, values, tr in runs:
                faults = [e for e in tr.events if e.get("mode") == "fault"]
                name = "; ".join([label] + [f"fault at {e['t']:.1f} s: {e['fault']}" for e in faults])
                ax.plot(t, values[row][:, col], color=colour, lw=width, alpha=0.85, label=name)
                for e in faults:
                    ax.axvline(e["t"], color=colour, ls=":", lw=1.0)
            ax.set_title(f"{title}, {ax_name}", fontsize=9)
            ax.set_ylabel(f"{sym} {ax_name} (N)")
    for ax in axs[-1]:
        ax.set_xlabel("t since activation (s)")
    axs[0, 0].legend(fontsize=7)
    fig.suptitle("wamrt fidelity: live against lock-step (dotted: a fault, where its run ends)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
