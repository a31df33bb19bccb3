"""Figures of the robustness map (matplotlib, Agg): heat maps of the SMC / ID I_e ratio and line plots
of each controller's I_e along each model-error axis. Values are the cells' ensemble medians (world x /
z, N for I_e); ``robustness.json`` holds the spread."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from wamrt.experiment.robustness import NOMINAL_ERRORS

AXIS_LABELS = {
    "link_scale": "link mass and inertia scale",
    "friction_scale": "joint friction scale",
    "payload_kg": "tool payload (kg)",
}


def _cell(data: dict[str, Any], **params: Any) -> dict[str, Any] | None:
    for c in data["cells"]:
        if all(c["params"][k] == v for k, v in params.items()):
            return c
    return None


def plot_ratio_maps(out: Path, data: dict[str, Any], ratio: str = "ratio") -> dict[str, str]:
    """One figure per world axis: rows model kinds, columns payloads, each panel the median ``ratio``
    over link scale (rows) x friction scale (columns), annotated; green at or below 0.5."""
    g = data["grid"]
    files: dict[str, str] = {}
    for ax_i, ax_name in enumerate(("x", "z")):
        fig, axes = plt.subplots(
            len(g["models"]),
            len(g["payload_kg"]),
            figsize=(3.2 * len(g["payload_kg"]), 2.8 * len(g["models"])),
            squeeze=False,
        )
        for r, model in enumerate(g["models"]):
            for col, payload in enumerate(g["payload_kg"]):
                ax = axes[r][col]
                z = np.full((len(g["link_scale"]), len(g["friction_scale"])), np.nan)
                for i, ls in enumerate(g["link_scale"]):
                    for j, fs in enumerate(g["friction_scale"]):
                        c = _cell(data, model=model, link_scale=ls, friction_scale=fs, payload_kg=payload)
                        if c is not None:
                            z[i, j] = c[ratio]["median"][ax_i]
                ax.imshow(z, cmap="RdYlGn_r", vmin=0.0, vmax=1.5, origin="lower", aspect="auto")
                for i in range(z.shape[0]):
                    for j in range(z.shape[1]):
                        mark = "*" if z[i, j] <= 0.5 else ""
                        ax.text(j, i, f"{z[i, j]:.2f}{mark}", ha="center", va="center", fontsize=8)
                ax.set_xticks(range(len(g["friction_scale"])), [f"{v:g}" for v in g["friction_scale"]])
                ax.set_yticks(range(len(g["link_scale"])), [f"{v:g}" for v in g["link_scale"]])
                ax.set_title(f"{model}, payload {payload:g} kg", fontsize=9)
                if col == 0:
                    ax.set_ylabel("link scale")
                if r == len(g["models"]) - 1:
                    ax.set_xlabel("friction scale")
        fig.suptitle(f"SMC / ID RMS I_e ({ratio}), {ax_name}: ensemble median (* <= 0.5)")
        fig.tight_layout()
        name = f"{ratio}_map_{ax_name}.png"
        fig.savefig(out / name, dpi=90)
        plt.close(fig)
        files[f"{ratio}_map_{ax_name}"] = name
    return files


def plot_lines(out: Path, data: dict[str, Any]) -> dict[str, str]:
    """I_e (t >= t_switch) of both controllers along each error axis, the others error-free: columns
    the axes, rows x / z; one line per controller and model kind; the 2 N line dashed."""
    g = data["grid"]
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), squeeze=False)
    styles = {"smc": "-", "id": "--"}
    for col, (axis, _) in enumerate(NOMINAL_ERRORS.items()):
        others = {a: v for a, v in NOMINAL_ERRORS.items() if a != axis}
        for model in g["models"]:
            cells = [_cell(data, model=model, **others, **{axis: v}) for v in g[axis]]
            xs = [v for v, c in zip(g[axis], cells, strict=True) if c is not None]
            for name in ("smc", "id"):
                for row in range(2):
                    med = [c[name]["impedance_error_rms"]["median"][row] for c in cells if c is not None]
                    lo = [c[name]["impedance_error_rms"]["min"][row] for c in cells if c is not None]
                    hi = [c[name]["impedance_error_rms"]["max"][row] for c in cells if c is not None]
                    ax = axes[row][col]
                    line = ax.plot(xs, med, styles[name], marker="o", label=f"{name}, {model}")[0]
                    ax.fill_between(xs, lo, hi, color=line.get_color(), alpha=0.12)
        for row, ax_name in enumerate(("x", "z")):
            ax = axes[row][col]
            ax.axhline(2.0, color="k", lw=0.8, ls=":")
            ax.set_yscale("log")
            ax.set_xlabel(AXIS_LABELS[axis])
            ax.set_ylabel(f"RMS I_e {ax_name} (N)")
            ax.grid(True, alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("RMS I_e along each model-error axis (others error-free): median, band = ensemble range")
    fig.tight_layout()
    fig.savefig(out / "impedance_error_lines.png", dpi=90)
    plt.close(fig)
    return {"impedance_error_lines": "impedance_error_lines.png"}


def plot_map(out: Path, data: dict[str, Any]) -> dict[str, str]:
    """Every figure of the map into ``out``; returns {figure id: file name}."""
    files = plot_ratio_maps(out, data, "ratio")
    files |= plot_ratio_maps(out, data, "ratio_initial")
    files |= plot_lines(out, data)
    return files
