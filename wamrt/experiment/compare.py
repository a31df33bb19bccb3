"""Run the three controllers (plus the explicit sign-switching SMC) on one scenario and compare them.

Writes ``<out>/<label>/`` per run (metrics.json, trace.npz, plots), the comparison figures (the paper's
Figs. 10-14 and the switching baseline) and ``<out>/summary.json`` mapping each run label to its metrics,
plus a ``checks`` table that evaluates the project's acceptance figures from the measured values.

With an ensemble (``ensemble > 1``), the comparison is repeated with the plant started ``k * ENSEMBLE_STEP``
rad off the scenario's pose on both joints (k = 1 .. n - 1; far below one encoder count, 8.5e-5 rad), and
``summary["ensemble"]`` holds every check's values over the members (member 0 is the main comparison).
The closed loop in contact is sensitive to such differences: a joint that reverses under the Stribeck
peak sticks or slips depending on the sign of a velocity estimate near zero, so a single run's figures
are one sample of a spread.

Pairings (which model each controller is given): ``equal`` gives every run the same nominal model and
compensator; ``paper`` is the comparison as the paper prints it (Sec. 5.1): the inverse-dynamics run uses
the identified Eq. (1) model (rigid body + Coulomb + viscous friction, ``PAPER_ID_NOMINAL``) with no
network term (Eq. (40)), the other runs keep the given model and compensator (the identified model and
its network by default).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from wamrt.compensator.artifacts import COULOMB_SUFFIX
from wamrt.config import Scenario
from wamrt.control.impedance import ImpedanceParams
from wamrt.experiment import PAIRINGS
from wamrt.experiment.provenance import provenance
from wamrt.experiment.runner import (
    TorqueCompensator,
    compensator_training_report,
    load_trace,
    run_experiment,
)

RUNS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("smc", "smc", {}),
    ("id", "id", {}),
    ("position", "position", {}),
    ("smc_sign", "smc", {"switching": "sign"}),
)
"""(label, controller, overrides of [controller.<name>]) of the comparison runs."""

PAPER_RUNS = RUNS[:2]
"""The runs of the ``paper`` pairing: the SMC and ID ones (the others are the ``equal`` pairing's)."""

ENSEMBLE_STEP = 1e-9
"""Start-pose offset between ensemble members, rad (about 1e-5 of an encoder count)."""

PAPER_ID_NOMINAL = "identified_coulomb"
"""The inverse-dynamics run's nominal model in the ``paper`` pairing: the identified Eq. (1) set (of the
identified set given as ``nominal`` when that is a path, ``PATH#coulomb``)."""


def run_models(
    pairing: str, controller: str, nominal: Any, compensator: Any
) -> tuple[Any, str | TorqueCompensator | None]:
    """The (nominal model, compensator) a run of ``controller`` gets in ``pairing``."""
    if pairing not in PAIRINGS:
        raise ValueError(f"unknown pairing {pairing!r} (known: {', '.join(PAIRINGS)})")
    if pairing == "paper" and controller == "id":
        if isinstance(nominal, str) and ("/" in nominal or nominal.endswith(".json")):
            # an identified set of another plant: its own Eq. (1) fit, not the shipped one's
            return nominal + COULOMB_SUFFIX, None
        return PAPER_ID_NOMINAL, None
    return nominal, compensator


def _with_overrides(scenario: Scenario, name: str, overrides: dict[str, Any]) -> Scenario:
    from wamrt.settings import replace

    if not overrides:
        return scenario
    table = {k: dict(v) for k, v in scenario.controller.items()}
    table.setdefault(name, {}).update(overrides)
    return replace(scenario, controller=table)


def ratio_of(a: float, b: float) -> float:
    """a / b; inf when b is not positive, NaN when either is NaN (no samples)."""
    if math.isnan(a) or math.isnan(b):
        return float("nan")
    return a / b if b > 0 else float("inf")


def checks(summary: dict[str, dict[str, Any]], wall_limit_s: float = 5.0) -> dict[str, Any]:
    """Acceptance figures, each {value, limit, ok}, computed from the runs' metrics."""
    out: dict[str, Any] = {}
    smc, idc, pos = summary.get("smc"), summary.get("id"), summary.get("position")
    sign = summary.get("smc_sign")
    if smc and idc:
        ratio = [
            s / i if i > 0 else float("inf")
            for s, i in zip(smc["impedance_error_rms"], idc["impedance_error_rms"], strict=True)
        ]
        out["smc_vs_id_impedance_error_ratio"] = {
            "value": ratio,
            "limit": 0.5,
            "ok": all(r <= 0.5 for r in ratio),
        }
        for key, name in (
            ("impedance_error_rms_initial", "smc_vs_id_impedance_error_ratio_initial"),
            ("impedance_error_rms_first_contact", "smc_vs_id_impedance_error_ratio_first_contact"),
        ):
            if key in smc and key in idc:
                rs = [ratio_of(a, b) for a, b in zip(smc[key], idc[key], strict=True)]
                out[name] = {"value": rs, "limit": 0.5, "ok": all(v <= 0.5 for v in rs)}
    if smc and pos:
        r = pos["force_peak"][0] / smc["force_peak"][0] if smc["force_peak"][0] > 0 else float("inf")
        out["position_vs_smc_peak_force_x"] = {"value": r, "limit": 5.0, "ok": r >= 5.0}
    if smc:
        pct = smc.get("force_estimate_rms_error_pct_of_peak")
        if pct is not None:
            out["force_estimate_error_pct_of_peak"] = {"value": pct, "limit": 5.0, "ok": max(pct) <= 5.0}
        base = smc.get("observer_baselines", {})
        if "gmo" in base:
            g = base["gmo"]["force_estimate_rms_error"]
            v = smc["force_estimate_rms_error"]
            out["force_estimate_vs_gmo"] = {
                "value": v,
                "baseline": g,
                "ok": all(a <= b for a, b in zip(v, g, strict=True)),
            }
        if "fd" in base:
            f = base["fd"]["velocity_estimate_rms_error"]
            v = smc["velocity_estimate_rms_error"]
            ratio = [a / b if b > 0 else float("inf") for a, b in zip(v, f, strict=True)]
            out["velocity_error_vs_fd_ratio"] = {
                "value": ratio,
                "limit": 0.5,
                "ok": all(r <= 0.5 for r in ratio),
            }
        out["wall_time_s"] = {
            "value": smc["wall_time_s"],
            "limit": wall_limit_s,
            "ok": smc["wall_time_s"] <= wall_limit_s,
        }
    if smc and sign:
        ci = [
            a / b if b > 0 else float("inf")
            for a, b in zip(smc["chattering_index"], sign["chattering_index"], strict=True)
        ]
        ie_ok = all(
            a <= b for a, b in zip(smc["impedance_error_rms"], sign["impedance_error_rms"], strict=True)
        )
        out["implicit_vs_sign_chattering_ratio"] = {
            "value": ci,
            "limit": 0.2,
            "ok": all(r <= 0.2 for r in ci) and ie_ok,
            "impedance_error_no_worse": ie_ok,
        }
    return out


def ensemble_summary(members: list[dict[str, Any]]) -> dict[str, Any]:
    """Every check over the ensemble's members: its values (one per member, a number or a per-axis list),
    the per-axis median / min / max and how many members passed."""
    import numpy as np

    out: dict[str, Any] = {"members": len(members), "offset_step_rad": ENSEMBLE_STEP, "checks": {}}
    for name in members[0]:
        vals = [m[name]["value"] for m in members if name in m]
        arr = np.array(vals, dtype=float).reshape(len(vals), -1)
        out["checks"][name] = {
            "values": vals,
            "median": [float(v) for v in np.median(arr, axis=0)],
            "min": [float(v) for v in arr.min(axis=0)],
            "max": [float(v) for v in arr.max(axis=0)],
            "passed": sum(1 for m in members if name in m and m[name]["ok"]),
            # A baseline (e.g. the momentum observer's error) is each member's own: no single value.
            "limit": members[0][name].get("limit"),
        }
    return out


ENSEMBLE_FIGURES = (
    "impedance_error_rms",
    "impedance_error_rms_initial",
    "impedance_error_rms_first_contact",
    "force_estimate_rms_error",
)
"""Per-run figures (x / z, N) whose spread over an ensemble is reported beside the checks'."""


def member_figures(runs: dict[str, Any]) -> dict[str, dict[str, list[float]]]:
    """{label: {figure: value}} of one member's runs, for ``ENSEMBLE_FIGURES``."""
    return {
        label: {f: list(m[f]) for f in ENSEMBLE_FIGURES if f in m}
        for label, m in runs.items()
        if isinstance(m, dict) and "controller" in m
    }


def figures_summary(members: list[dict[str, dict[str, list[float]]]]) -> dict[str, Any]:
    """Per run label and figure, the per-axis median / min / max over the members (NaN where a member
    has no samples, e.g. no contact, is left out)."""
    import numpy as np

    out: dict[str, Any] = {}
    for label, figs in members[0].items():
        out[label] = {}
        for f in figs:
            arr = np.array([m[label][f] for m in members], dtype=float)
            stats: dict[str, list[float]] = {"median": [], "min": [], "max": []}
            for col in arr.T:
                fin = col[np.isfinite(col)]
                stats["median"].append(float(np.median(fin)) if fin.size else float("nan"))
                stats["min"].append(float(fin.min()) if fin.size else float("nan"))
                stats["max"].append(float(fin.max()) if fin.size else float("nan"))
            out[label][f] = stats
    return out


def run_member(
    scenario: Scenario,
    k: int,
    *,
    runs: tuple[tuple[str, str, dict[str, Any]], ...] = RUNS,
    duration: float = 10.0,
    rate_hz: float = 500.0,
    observer: str | None = None,
    seed: int = 0,
    bus: str = "inprocess",
    nominal: Any = "identified",
    compensator: str | TorqueCompensator | None = "default",
    pairing: str = "equal",
    out: Path | None = None,
    shadow_observers: tuple[str, ...] | None = None,
) -> dict[str, dict[str, Any]]:
    """Ensemble member ``k`` of a comparison: every run of ``runs`` with the plant started
    ``k * ENSEMBLE_STEP`` rad off the scenario's pose on both joints, each with its pairing's models.
    Returns {label: metrics}. With ``out`` (member 0 of ``compare``), each run writes its outputs and
    plots to ``out/<label>``. ``shadow_observers``: see ``run_experiment`` (None: its default)."""
    off = k * ENSEMBLE_STEP
    result: dict[str, dict[str, Any]] = {}
    for label, name, overrides in runs:
        nom, comp = run_models(pairing, name, nominal, compensator)
        result[label] = run_experiment(
            _with_overrides(scenario, name, overrides),
            name,
            observer,
            duration,
            out / label if out is not None else None,
            seed,
            rate_hz,
            bus,
            nominal=nom,
            compensator=comp,
            shadow_observers=shadow_observers,
            plots=out is not None,
            label=label,
            start_offset=(off, off),
        )
    return result


def compare(
    scenario: Scenario,
    out_dir: str | Path,
    duration: float = 10.0,
    rate_hz: float = 500.0,
    observer: str | None = None,
    seed: int = 0,
    bus: str = "inprocess",
    *,
    nominal: str = "identified",
    compensator: str | TorqueCompensator | None = "default",
    runs: tuple[tuple[str, str, dict[str, Any]], ...] = RUNS,
    ensemble: int = 1,
    progress: Any = None,
    pairing: str = "equal",
) -> dict[str, Any]:
    """Run ``runs`` on ``scenario``; write per-run outputs, comparison plots and ``summary.json``.
    Returns the summary: {label: metrics, ..., "checks": {...}, "plots": {...}, "compensation": {...},
    "pairing": ..., "ensemble": {...} (``ensemble > 1``)}. ``progress(done, total)`` is called after each
    ensemble member (member 0 included). ``pairing``: ``equal`` or ``paper`` (module docstring)."""
    if ensemble < 1:
        raise ValueError(f"ensemble must be >= 1, got {ensemble}")
    run_models(pairing, "id", nominal, compensator)  # refuses an unknown pairing before any run
    started = provenance()
    from wamrt.experiment.plots import plot_compare

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {}
    traces: dict[str, tuple[dict[str, list[float]], dict[str, Any]]] = {}

    common: dict[str, Any] = dict(
        runs=runs,
        duration=duration,
        rate_hz=rate_hz,
        observer=observer,
        seed=seed,
        bus=bus,
        nominal=nominal,
        compensator=compensator,
        pairing=pairing,
    )
    # Member 0 writes every run's outputs and plots; later ensemble members nothing.
    for label, m in run_member(scenario, 0, out=out, **common).items():
        summary[label] = m
        cols, _ = load_trace(out / label / "trace.npz")
        traces[label] = (cols, m)
    summary["checks"] = checks({k: v for k, v in summary.items() if isinstance(v, dict)})
    summary["pairing"] = pairing
    summary["plots"] = plot_compare(out, traces, ImpedanceParams(*scenario.impedance.matrices()))
    report = compensator_training_report(compensator)  # the training report of the SMC's network
    if report is not None:
        summary["compensation"] = report
    if ensemble > 1:
        if progress is not None:
            progress(1, ensemble)
        members = [summary["checks"]]
        figs = [member_figures(summary)]
        for k in range(1, ensemble):
            runs_k = run_member(scenario, k, **common)
            members.append(checks(runs_k))
            figs.append(member_figures(runs_k))
            if progress is not None:
                progress(k + 1, ensemble)
        summary["ensemble"] = ensemble_summary(members)
        summary["ensemble"]["figures"] = figures_summary(figs)
    summary["provenance"] = started
    (out / "summary.json").write_text(json.dumps(summary, indent=2, allow_nan=True) + "\n")
    return summary
