"""The guard on the published science: the headline figures of the default ``--compare`` run, each within a
band taken from the committed ensemble (``docs/results/summary.json``'s ``ensemble``: every member's figure
lies in [min, max]; the band widens that by :data:`MARGIN`). A change that moves a headline figure out of
its band (a worse observer, a weaker controller gain, a lost compensator) fails ``make test``; regenerating
the results (``wamrt experiment --compare --ensemble 16 --out docs/results``) moves the bands in the same
commit, visibly.
"""

from __future__ import annotations

from typing import Any

FIGURES: tuple[tuple[str, str], ...] = (
    ("smc", "impedance_error_rms"),
    ("id", "impedance_error_rms"),
    ("smc", "impedance_error_rms_initial"),
    ("smc", "force_estimate_rms_error"),
    ("id", "force_estimate_rms_error"),
)
"""(run, figure) of a comparison's runs guarded (those its ensemble records), N, x / z."""
CHECKS: tuple[str, ...] = (
    "smc_vs_id_impedance_error_ratio",
    "position_vs_smc_peak_force_x",
    "force_estimate_error_pct_of_peak",
    "velocity_error_vs_fd_ratio",
    "implicit_vs_sign_chattering_ratio",
)
"""Acceptance checks guarded (their values, whatever their verdict)."""
MARGIN = 0.10
"""The band: [min / (1 + MARGIN), max x (1 + MARGIN)] of the ensemble's members, per element."""


def _as_list(v: Any) -> list[float]:
    return [float(x) for x in v] if isinstance(v, list) else [float(v)]


def bands(summary: dict[str, Any], margin: float = MARGIN) -> dict[str, list[tuple[float, float]]]:
    """Per guarded figure (``run.figure`` or ``check``), one (low, high) per element, from a summary with an
    ``ensemble``. ValueError when the summary has none."""
    ens = summary.get("ensemble")
    if not isinstance(ens, dict):
        raise ValueError("the summary has no ensemble: run --compare --ensemble N (N >= 2) for the bands")
    out: dict[str, list[tuple[float, float]]] = {}
    for run, fig in FIGURES:
        f = ens["figures"][run][fig]
        out[f"{run}.{fig}"] = [
            (lo / (1.0 + margin), hi * (1.0 + margin))
            for lo, hi in zip(_as_list(f["min"]), _as_list(f["max"]), strict=True)
        ]
    for name in CHECKS:
        members = [_as_list(v) for v in ens["checks"][name]["values"]]
        out[name] = [
            (min(col) / (1.0 + margin), max(col) * (1.0 + margin)) for col in zip(*members, strict=True)
        ]
    return out


def headline(summary: dict[str, Any]) -> dict[str, list[float]]:
    """The guarded figures of a comparison's default run (member 0)."""
    out = {f"{run}.{fig}": _as_list(summary[run][fig]) for run, fig in FIGURES}
    out.update({name: _as_list(summary["checks"][name]["value"]) for name in CHECKS})
    return out


def violations(values: dict[str, list[float]], band: dict[str, list[tuple[float, float]]]) -> list[str]:
    """One line per figure element outside its band (empty: the science holds)."""
    out = []
    for name, b in band.items():
        for i, ((lo, hi), v) in enumerate(zip(b, values[name], strict=True)):
            if not lo <= v <= hi:
                out.append(f"{name}[{i}] = {v:.4g} outside [{lo:.4g}, {hi:.4g}]")
    return out
