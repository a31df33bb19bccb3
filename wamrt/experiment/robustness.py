"""The robustness map (``wamrt experiment --robustness``): the SMC and inverse-dynamics impedance
controllers over a grid of model errors they do not know about.

Axes (``Grid``): the emulated arm's link masses and inertias scaled together (``link_scale``: its
``[emulator] mass_scale`` and ``inertia_scale``), its joint friction scaled (``friction_scale``), a point
payload at the tool (``payload_kg``, kg), and the nominal-model kind both controllers are given
(``MODEL_KINDS``: datasheet, identified, identified + network). The errors are emulator settings
(``sim_backend.plant_errors``); the controllers and the observer keep their nominal model and never read
the plant's parameters.

Each cell is an ensemble exactly as ``compare`` builds one: members k = 0 .. n - 1 started
``k * ENSEMBLE_STEP`` rad off the scenario's pose, each member the ``smc`` and ``id`` runs of
``compare.run_member`` (the same ``run_experiment`` path; no shadow observers, which never touch the
loop). Per member and controller: the ground-truth RMS I_e (t >= t_switch, N, world x / z), the same over
the initial phase (t < t_switch, and the first 0.5 s of contact), the HOSM force-estimate RMS error (N)
and whether the run diverged (``divergence``); per member the SMC / ID ratios. Each cell reports, per
figure and axis, the median, min and max over the members whose figure is finite, and how many those
were.

With a ``calibrate`` hook (``wamrt.calibration.cell.calibrated_nominal``, which sits above this package),
each cell's nominal model first gets its gravity from the calibration procedure run on that cell's own
plant (``wamrt calibrate --lockstep``), as an operator runs ``wamrt calibrate`` after fitting a tool: the
map of what the calibration leaves. A calibration that fails makes every member of its cell diverged, with
the reason.

Members run in worker processes (``jobs``), or on a Dask distributed cluster (``scheduler``,
``wamrt.experiment.cluster``), one (cell, member) per task, and are gathered in grid order, so
``robustness.json`` is the same for a given grid, duration and seed whatever the number of workers or where
they run, but for its ``provenance`` (commit, date, command, machine); it holds no wall time (the command
prints it).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wamrt.config import SafetySettings, Scenario, scenario_from_table
from wamrt.experiment.compare import ENSEMBLE_STEP, RUNS, ratio_of, run_member
from wamrt.gravity.fit import CalibrationError
from wamrt.settings import replace

MODEL_KINDS: dict[str, tuple[str, str | None]] = {
    "datasheet": ("datasheet", None),
    "identified": ("identified", None),
    "identified+network": ("identified", "default"),
}
"""Nominal-model kind -> (nominal model, compensator) given to both controllers."""

MIN_ENSEMBLE = 8
"""Members per cell the command requires (smaller only with its test-only option)."""

IE_DIVERGED_N = 100.0
"""An RMS I_e above this (N, either axis) counts as divergence (position control, stiff against the
surface, reaches 39 N)."""

JOINT_STOP_MARGIN = 0.01
"""A joint within this of a URDF stop (rad) counts as having hit it."""

Q_STOPS: tuple[tuple[float, float], tuple[float, float]] = ((-2.2, 2.0), (-0.9, 3.15))
"""The emulated arm's joint stops (rad), q1 (its lower stop is ``emulator.q1_lower``) and q2
(``sim_backend.urdf.render_urdf``)."""

CONTROLLERS = ("smc", "id")
FIGURES = (
    "impedance_error_rms",
    "impedance_error_rms_initial",
    "impedance_error_rms_first_contact",
    "force_estimate_rms_error",
)
"""Per-controller figures of a member (each x / z, N)."""
RATIOS = (
    ("ratio", "impedance_error_rms"),
    ("ratio_initial", "impedance_error_rms_initial"),
    ("ratio_first_contact", "impedance_error_rms_first_contact"),
)
"""SMC / ID ratios of a member: (name, figure)."""


@dataclass(frozen=True, slots=True)
class Cell:
    """One point of the map: the nominal-model kind and the plant's model errors."""

    model: str
    link_scale: float
    friction_scale: float
    payload_kg: float

    def scenario(self, base: Scenario) -> Scenario:
        """``base`` with this cell's model errors in its ``[emulator]`` table."""
        emu = replace(
            base.emulator,
            mass_scale=self.link_scale,
            inertia_scale=self.link_scale,
            friction_scale=self.friction_scale,
            payload_kg=self.payload_kg,
        )
        return replace(base, emulator=emu)

    def params(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, slots=True)
class Grid:
    """The map's axes; every combination is a cell (models outermost, payload innermost)."""

    link_scale: tuple[float, ...] = (0.7, 1.0, 1.3)
    friction_scale: tuple[float, ...] = (0.5, 1.0, 2.0)
    payload_kg: tuple[float, ...] = (0.0, 1.0, 2.0)
    models: tuple[str, ...] = tuple(MODEL_KINDS)

    def validate(self) -> None:
        for m in self.models:
            if m not in MODEL_KINDS:
                raise ValueError(f"unknown model kind {m!r} (known: {', '.join(MODEL_KINDS)})")
        for name in ("link_scale", "friction_scale", "payload_kg", "models"):
            if not getattr(self, name):
                raise ValueError(f"grid axis {name} is empty")

    def cells(self) -> list[Cell]:
        return [
            Cell(m, ls, fs, p)
            for m in self.models
            for ls in self.link_scale
            for fs in self.friction_scale
            for p in self.payload_kg
        ]


NOMINAL_ERRORS = {"link_scale": 1.0, "friction_scale": 1.0, "payload_kg": 0.0}
"""The axes' values of the error-free plant."""


def divergence(metrics: dict[str, Any], q1_lower: float) -> str | None:
    """Why a finished run counts as diverged, or None: a non-finite figure, a joint at a stop, a joint
    faster than the daemon's velocity limit (its fault), or an RMS I_e above ``IE_DIVERGED_N``."""
    ie = metrics["impedance_error_rms"] + metrics["impedance_error_rms_initial"]
    if any(math.isnan(v) or math.isinf(v) for v in ie):
        return "non-finite I_e"
    stops = ((q1_lower, Q_STOPS[0][1]), Q_STOPS[1])
    for i, ((lo, hi), (qmin, qmax)) in enumerate(zip(stops, metrics["joint_range"], strict=True)):
        if qmin <= lo + JOINT_STOP_MARGIN or qmax >= hi - JOINT_STOP_MARGIN:
            return f"q{i + 1} at its stop"
    vlim = SafetySettings().velocity_limit
    for i, v in enumerate(metrics["joint_speed_max"]):
        if v > vlim[i]:
            return f"q{i + 1} faster than {vlim[i]:g} rad/s (velocity fault)"
    if max(metrics["impedance_error_rms"]) > IE_DIVERGED_N:
        return f"I_e above {IE_DIVERGED_N:g} N"
    return None


def _nan2() -> list[float]:
    return [float("nan"), float("nan")]


CellCalibration = Callable[["Cell", Scenario, float], Any]
"""``calibrate(cell, base scenario, rate_hz)`` -> the cell's nominal model with its calibrated gravity, or a
``CalibrationError`` (``wamrt.calibration.cell.calibrated_nominal``; a picklable module-level function, so
that worker processes can run it)."""


def run_cell_member(
    cell: Cell,
    k: int,
    base: Scenario,
    duration: float,
    rate_hz: float,
    seed: int,
    calibrate: CellCalibration | None = None,
) -> dict[str, Any]:
    """Member ``k`` of ``cell``: per controller its figures and divergence, and the SMC / ID ratios.
    ``calibrate``: both controllers get the cell's nominal model with the gravity it returns."""
    scenario = cell.scenario(base)
    nominal: Any
    nominal, compensator = MODEL_KINDS[cell.model]
    out: dict[str, Any] = {}
    if calibrate is not None:
        try:
            nominal = calibrate(cell, base, rate_hz)
        except CalibrationError as e:
            failed = {f: _nan2() for f in FIGURES} | {"diverged": f"calibration failed ({e})"}
            out = {name: dict(failed) for name in CONTROLLERS}
            for rname, _ in RATIOS:
                out[rname] = _nan2()
            return out
    for name in CONTROLLERS:
        run = next(r for r in RUNS if r[0] == name)
        try:
            m = run_member(
                scenario,
                k,
                runs=(run,),
                duration=duration,
                rate_hz=rate_hz,
                observer="hosm",
                seed=seed,
                nominal=nominal,
                compensator=compensator,
                shadow_observers=(),
            )[name]
        except (FloatingPointError, ArithmeticError) as e:
            out[name] = {f: _nan2() for f in FIGURES} | {"diverged": f"non-finite ({e})"}
            continue
        figs: dict[str, Any] = {f: list(m[f]) for f in FIGURES}
        figs["diverged"] = divergence(m, scenario.emulator.q1_lower)
        out[name] = figs
    for rname, fig in RATIOS:
        out[rname] = [ratio_of(a, b) for a, b in zip(out["smc"][fig], out["id"][fig], strict=True)]
    return out


def _task(
    args: tuple[Cell, int, dict[str, Any], float, float, int, CellCalibration | None],
) -> dict[str, Any]:
    """A worker's (cell, member); the scenario travels as its table (the compiled trajectory class does
    not pickle) and is rebuilt here."""
    cell, k, table, duration, rate_hz, seed, calibrate = args
    return run_cell_member(cell, k, scenario_from_table(table), duration, rate_hz, seed, calibrate)


def _stats(values: Sequence[Sequence[float]]) -> dict[str, Any]:
    """Per axis: median / min / max over the finite values, and how many members had one."""
    arr = np.array(values, dtype=float).reshape(len(values), -1)
    med, lo, hi, n = [], [], [], []
    for col in arr.T:
        fin = col[np.isfinite(col)]
        n.append(int(fin.size))
        if fin.size:
            med.append(float(np.median(fin)))
            lo.append(float(fin.min()))
            hi.append(float(fin.max()))
        else:
            med.append(float("nan"))
            lo.append(float("nan"))
            hi.append(float("nan"))
    return {"median": med, "min": lo, "max": hi, "members": n}


def cell_summary(cell: Cell, members: list[dict[str, Any]]) -> dict[str, Any]:
    """A cell's entry of ``robustness.json``: its parameters and every figure's statistics."""
    out: dict[str, Any] = {"params": cell.params(), "members": len(members)}
    for name in CONTROLLERS:
        c: dict[str, Any] = {f: _stats([m[name][f] for m in members]) for f in FIGURES}
        reasons = [m[name]["diverged"] for m in members if m[name]["diverged"]]
        c["diverged"] = len(reasons)
        c["diverged_reasons"] = sorted(set(reasons))
        out[name] = c
    for rname, _ in RATIOS:
        out[rname] = _stats([m[rname] for m in members])
    return out


def run_map(
    out_dir: str | Path,
    *,
    grid: Grid | None = None,
    ensemble: int = MIN_ENSEMBLE,
    jobs: int | None = None,
    seed: int = 0,
    duration: float = 10.0,
    rate_hz: float = 500.0,
    scenario: Scenario | None = None,
    plots: bool = True,
    progress: Callable[[int, int], None] | None = None,
    scheduler: str | None = None,
    calibrate: CellCalibration | None = None,
) -> dict[str, Any]:
    """Run the map; write ``out_dir/robustness.json`` (and the figures with ``plots``); return its
    content. ``jobs``: worker processes (None: every CPU; 1: this process). ``scheduler``: instead, the
    address of a Dask scheduler whose workers run the tasks, or ``local:N`` for a loopback cluster of N
    worker processes (``wamrt.experiment.cluster``; needs ``wamrt[distributed]``). ``progress(done,
    total)`` after each (cell, member). ``calibrate``: each cell's gravity is calibrated on its own plant
    first (:data:`CellCalibration`)."""
    grid = grid or Grid()
    grid.validate()
    if ensemble < 1:
        raise ValueError(f"ensemble must be >= 1, got {ensemble}")
    if jobs is not None and scheduler is not None:
        raise ValueError("jobs and scheduler are exclusive: worker processes here, or a Dask cluster's")
    if scheduler is not None:
        from wamrt.experiment.cluster import local_workers, require_distributed

        # Refused before anything runs: a malformed local:N, Dask missing.
        local_workers(scheduler)
        require_distributed()
    jobs = jobs or os.cpu_count() or 1
    base = scenario or Scenario()
    cells = grid.cells()
    table = base.to_table()
    if scenario_from_table(table) != base:
        raise ValueError("the scenario does not survive its table (needed by the worker processes)")
    tasks = [(c, k, table, duration, rate_hz, seed, calibrate) for c in cells for k in range(ensemble)]
    results: list[dict[str, Any]] = []
    if scheduler is not None:
        from wamrt.experiment.cluster import map_in_order

        results = map_in_order(scheduler, _task, tasks, progress)
    elif jobs == 1:
        for t in tasks:
            results.append(_task(t))
            if progress is not None:
                progress(len(results), len(tasks))
    else:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        # spawn: fresh interpreters (no PyBullet or thread state inherited from this one).
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx) as pool:
            for r in pool.map(_task, tasks, chunksize=1):
                results.append(r)
                if progress is not None:
                    progress(len(results), len(tasks))
    data: dict[str, Any] = {
        "grid": {
            "link_scale": list(grid.link_scale),
            "friction_scale": list(grid.friction_scale),
            "payload_kg": list(grid.payload_kg),
            "models": list(grid.models),
        },
        "model_kinds": {k: {"nominal": v[0], "compensator": v[1] or "none"} for k, v in MODEL_KINDS.items()},
        "ensemble": ensemble,
        "offset_step_rad": ENSEMBLE_STEP,
        "seed": seed,
        "duration_s": duration,
        "rate_hz": rate_hz,
        "observer": "hosm",
        "gravity_calibration": calibrate is not None,
        "limits": {"ratio": 0.5, "smc_impedance_error_n": 2.0, "ie_diverged_n": IE_DIVERGED_N},
        "cells": [cell_summary(c, results[i * ensemble : (i + 1) * ensemble]) for i, c in enumerate(cells)],
    }
    data["findings"] = findings(data)
    from wamrt.experiment.provenance import provenance

    # Where the map came from (commit, date, command, machine): the one part that differs between runs.
    data["provenance"] = provenance()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "robustness.json").write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    if plots:
        from wamrt.experiment.robustness_plots import plot_map

        data["plots"] = plot_map(out, data)
        (out / "robustness.json").write_text(json.dumps(data, indent=2, allow_nan=True) + "\n")
    return data


# -- what the map says ------------------------------------------------------------------------------------


def _holds(c: dict[str, Any], limit: float, ratio: str = "ratio") -> bool:
    """The ratio's median at most ``limit`` on both axes."""
    return all(v <= limit for v in c[ratio]["median"])


def _smc_below(c: dict[str, Any], limit: float, stat: str = "median") -> bool:
    """The SMC's I_e (t >= t_switch) below ``limit`` on both axes (``stat``: the ensemble median, or max:
    every member), no member diverged and every member with a finite figure."""
    s = c["smc"]
    fig = s["impedance_error_rms"]
    return s["diverged"] == 0 and all(v < limit for v in fig[stat]) and min(fig["members"]) == c["members"]


def is_unstable(reason: str) -> bool:
    """A divergence reason that is instability (non-finite values, the velocity fault, a huge I_e), not a
    joint resting against its stop."""
    return "at its stop" not in reason


def error_size(p: dict[str, Any]) -> float:
    """A cell's model error as one number, the largest relative departure of its axes from the error-free
    plant: |s - 1| for the link scale, max(f, 1 / f) - 1 for the friction factor f, and the payload over
    the forearm's mass (1.0651 kg)."""
    fs = p["friction_scale"]
    fr = (max(fs, 1.0 / fs) - 1.0) if fs > 0 else math.inf
    return max(abs(p["link_scale"] - 1.0), fr, p["payload_kg"] / 1.0651)


def findings(data: dict[str, Any]) -> dict[str, Any]:
    """The map's verdicts: cells where the paper's claim holds (SMC / ID ratio median <= 0.5 on both
    axes) and on one axis only; per model kind and axis, the errors (others error-free) at which the SMC
    keeps I_e < 2 N on both axes (ensemble median, no member diverged), and the largest such cell overall;
    the cells where the ID (or SMC) controller diverged, and those of them where it went unstable (a
    reason other than a joint at its stop)."""
    lim = data["limits"]
    cells = data["cells"]
    holds = [c["params"] for c in cells if _holds(c, lim["ratio"])]
    one_axis = [
        {**c["params"], "axis": "x" if c["ratio"]["median"][0] <= lim["ratio"] else "z"}
        for c in cells
        if not _holds(c, lim["ratio"]) and min(c["ratio"]["median"]) <= lim["ratio"]
    ]
    per_axis: dict[str, dict[str, Any]] = {}
    for model in data["grid"]["models"]:
        per_axis[model] = {}
        for axis in NOMINAL_ERRORS:
            others = {a: v for a, v in NOMINAL_ERRORS.items() if a != axis}
            line = [
                c
                for c in cells
                if c["params"]["model"] == model and all(c["params"][a] == v for a, v in others.items())
            ]
            ok = [c["params"][axis] for c in line if _smc_below(c, lim["smc_impedance_error_n"])]
            per_axis[model][axis] = {
                "values": [c["params"][axis] for c in line],
                "smc_below_2n": ok,
                "all": len(ok) == len(line),
            }
    below = [c for c in cells if _smc_below(c, lim["smc_impedance_error_n"])]
    largest = max(below, key=lambda c: (error_size(c["params"]), str(c["params"])), default=None)
    diverged = {
        name: [
            {**c["params"], "members": c[name]["diverged"], "reasons": c[name]["diverged_reasons"]}
            for c in cells
            if c[name]["diverged"]
        ]
        for name in ("id", "smc")
    }
    unstable_only = {
        name: [
            {**u, "reasons": [r for r in u["reasons"] if is_unstable(r)]}
            for u in lst
            if any(is_unstable(r) for r in u["reasons"])
        ]
        for name, lst in diverged.items()
    }

    def median_range(name: str) -> list[list[float]]:
        """Per axis, [min, max] over the cells of a ratio's median (finite ones)."""
        arr = np.array([c[name]["median"] for c in cells], dtype=float).reshape(len(cells), -1)
        out = []
        for col in arr.T:
            fin = col[np.isfinite(col)]
            out.append([float(fin.min()), float(fin.max())] if fin.size else [math.nan, math.nan])
        return out

    return {
        "cells": len(cells),
        "claim_holds": holds,
        "claim_holds_initial": [c["params"] for c in cells if _holds(c, lim["ratio"], "ratio_initial")],
        "claim_holds_first_contact": [
            c["params"] for c in cells if _holds(c, lim["ratio"], "ratio_first_contact")
        ],
        "claim_holds_one_axis": one_axis,
        "smc_below_2n_cells": len(below),
        "smc_below_2n_cells_every_member": sum(
            1 for c in cells if _smc_below(c, lim["smc_impedance_error_n"], "max")
        ),
        "smc_below_2n_along_axes": per_axis,
        "smc_below_2n_largest_error": largest["params"] if largest else None,
        "smc_below_2n_largest_error_size": error_size(largest["params"]) if largest else None,
        "diverged": diverged,
        "unstable": unstable_only,
        "ratio_median_range": median_range("ratio"),
        "ratio_initial_median_range": median_range("ratio_initial"),
        "ratio_first_contact_median_range": median_range("ratio_first_contact"),
    }
