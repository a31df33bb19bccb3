"""The results page's sections on where the SMC beats inverse dynamics: the two pairings of
``compare`` (``equal``, ``paper``) side by side with their ensemble spread and initial-phase I_e, and the
robustness map (``robustness.json``) with what it says. Markdown lines; ``results_doc`` places them."""

from __future__ import annotations

import math
import statistics
from typing import Any

PHASES = (
    ("impedance_error_rms", "smc_vs_id_impedance_error_ratio", "t >= 2 s (contact phase)"),
    ("impedance_error_rms_initial", "smc_vs_id_impedance_error_ratio_initial", "t < 2 s (approach)"),
    (
        "impedance_error_rms_first_contact",
        "smc_vs_id_impedance_error_ratio_first_contact",
        "first 0.5 s of contact",
    ),
)
"""(run figure, check, phase label) of the I_e comparisons."""

AXIS_NAMES = {"link_scale": "link mass and inertia scale", "friction_scale": "joint friction scale"}


def _g(v: float) -> str:
    if isinstance(v, float) and (math.isnan(v) or math.isinf(v)):
        return str(v)
    return f"{v:.3g}"


def _pair(v: list[float]) -> str:
    return " / ".join(_g(x) for x in v)


def _spread(st: dict[str, Any]) -> str:
    """'median (min-max)' per axis, x / z."""
    return " / ".join(
        f"{_g(m)} ({_g(a)}-{_g(b)})" for m, a, b in zip(st["median"], st["min"], st["max"], strict=True)
    )


def _vals(v: list[float]) -> str:
    return ", ".join(f"{x:g}" for x in v)


def _models(summary: dict[str, Any], label: str) -> str:
    m = summary.get(label, {})
    return f"{m.get('nominal_model', '?')} / {m.get('compensator', '?')}"


def _pairing_rows(name: str, s: dict[str, Any]) -> tuple[list[str], list[str]]:
    ens = s.get("ensemble")
    ratio_cells, ie_rows = [], []
    for fig, check, phase in PHASES:
        c = s.get("checks", {}).get(check)
        if c is None:
            ratio_cells.append("")
            continue
        cell = _pair(c["value"])
        if ens and check in ens["checks"]:
            e = ens["checks"][check]
            cell += f"; {_spread(e)}, {e['passed']} of {ens['members']}"
        ratio_cells.append(cell)
        figs = ens.get("figures", {}) if ens else {}
        if "smc" in figs and fig in figs["smc"]:
            ie_rows.append(f"| {name} | {phase} | {_spread(figs['smc'][fig])} | {_spread(figs['id'][fig])} |")
        elif fig in s.get("smc", {}):
            ie_rows.append(f"| {name} | {phase} | {_pair(s['smc'][fig])} | {_pair(s['id'][fig])} |")
    row = f"| {name} | {_models(s, 'smc')} | {_models(s, 'id')} | " + " | ".join(ratio_cells) + " |"
    return [row], ie_rows


def pairing_section(equal: dict[str, Any], paper: dict[str, Any] | None, paper_dir: str) -> list[str]:
    """The SMC vs ID comparison in both pairings: ratios (member 0; ensemble median (min-max), members
    passing <= 0.5) per phase, and each controller's I_e per phase with its spread."""
    ens = equal.get("ensemble")
    n = ens["members"] if isinstance(ens, dict) else 1
    lines = [
        "",
        "## SMC vs inverse dynamics: the two pairings",
        "",
        "`equal` (the tables above): both controllers get the same nominal model and compensator. "
        "`paper`: the comparison as the paper prints it (Sec. 5.1): the inverse-dynamics controller of "
        "Eq. (40) with the identified Eq. (1) model (rigid body + Coulomb + viscous friction, no Stribeck "
        "term: "
        "`identified_coulomb`) and no network term, the SMC with the identified model and its network. "
        f"Regenerate with `wamrt experiment --compare --pairing paper --ensemble {n} --out docs/results` "
        f"(runs and figures in [{paper_dir}/]({paper_dir}/)). I_e is the ground-truth RMS impedance error "
        "(N, x / z); each ratio cell is member 0, then the ensemble's median (min-max) and how many members "
        "reach <= 0.5.",
        "",
        "| pairing | SMC model / compensator | ID model / compensator | SMC / ID, t >= 2 s | SMC / ID, "
        "t < 2 s | SMC / ID, first 0.5 s of contact |",
        "|---|---|---|---|---|---|",
    ]
    ie: list[str] = []
    for name, s in (("equal", equal), ("paper", paper)):
        if s is None:
            continue
        rows, ie_rows = _pairing_rows(name, s)
        lines += rows
        ie += ie_rows
    if paper is None:
        lines += ["", "The paper pairing has not been run (`--pairing paper`)."]
    lines += [
        "",
        f"Each controller's I_e per phase, ensemble median (min-max) over {n} members, x / z (N):",
        "",
        "| pairing | phase | SMC | ID |",
        "|---|---|---|---|",
        *ie,
    ]
    return lines


def _cell_name(p: dict[str, Any]) -> str:
    return f"links x{p['link_scale']:g}, friction x{p['friction_scale']:g}, payload {p['payload_kg']:g} kg"


def _limits_line(model: str, along: dict[str, Any]) -> str:
    parts = []
    for axis, a in along.items():
        ok = a["smc_below_2n"]
        label = AXIS_NAMES.get(axis, "payload (kg)")
        if not ok:
            parts.append(f"{label}: none of {_vals(a['values'])}")
        elif a["all"]:
            parts.append(f"{label}: all of {_vals(a['values'])}")
        else:
            parts.append(f"{label}: only {_vals(ok)} of {_vals(a['values'])}")
    return f"- `{model}`: " + "; ".join(parts)


def _force_error(data: dict[str, Any], model: str, link: float, payload: float) -> list[float] | None:
    """The SMC run's force-estimate error (ensemble median, x / z, N) in one cell of the map, if mapped."""
    for c in data["cells"]:
        p = c["params"]
        if (p["model"], p["link_scale"], p["friction_scale"], p["payload_kg"]) == (model, link, 1.0, payload):
            fe = c["smc"]["force_estimate_rms_error"]
            return list(fe["median"]) if isinstance(fe, dict) else list(fe)
    return None


def why(data: dict[str, Any]) -> str:
    """The mechanism behind the map, in words; its figures are the map's own (the identified + network
    model's cells: error-free, links 30 % heavier, the largest payload)."""
    model = "identified+network"
    grid = data["grid"]
    links, payloads = max(grid["link_scale"]), max(grid["payload_kg"])

    def fe(link: float, payload: float) -> str:
        v = _force_error(data, model, link, payload)
        return " / ".join(f"{x:.2g}" for x in v) + " N" if v else "not mapped"

    return (
        "Why. Both controllers impose the target impedance on the force the HOSM observer estimates, and the "
        "observer shares their nominal model. A model error the controllers do not know about is a torque "
        "the observer cannot tell from contact: its lumped disturbance takes it as an external force, so the "
        f"force estimate is off by the model error (the SMC run's force-estimate error, x / z, on `{model}`: "
        f"{fe(1.0, 0.0)} with the error-free plant, {fe(links, 0.0)} with the links x {links:g}, "
        f"{fe(1.0, payloads)} with a {payloads:g} kg payload, whose m g is along z). Both controllers then "
        "yield to that phantom force exactly as the target impedance says they should yield to a real one, "
        "and the ground-truth I_e of both becomes that force-estimate error: their ratio goes to 1. The "
        "sliding term makes the SMC robust to model error in the arm's dynamics, but not to an error in the "
        "force it is told about. A payload's phantom force pushes the tool down against K_d (20 N against "
        "200 N/m: about 0.1 m), and q1, which starts at -2.09 rad, can come to rest on its -2.2 rad stop: "
        "both controllers do it, it is the impedance law's compliance, not instability (where the SMC "
        "instead trips the velocity fault, it is the same fall, faster)."
    )


def _by_payload(cells: list[dict[str, Any]]) -> str:
    """The cells grouped by payload: '<payload> kg: <n> cells (<k> of their members), ...' and, for a
    short list, the cells themselves."""
    groups: dict[float, list[dict[str, Any]]] = {}
    for p in cells:
        groups.setdefault(p["payload_kg"], []).append(p)
    parts = [
        f"payload {pl:g} kg: {len(g)} cells ({sum(p['members'] for p in g)} members)"
        for pl, g in sorted(groups.items())
    ]
    text = "; ".join(parts)
    if len(cells) <= 4:
        text += " (" + "; ".join(f"`{p['model']}` {_cell_name(p)}" for p in cells) + ")"
    return text + " (the table's last column)."


def robustness_section(data: dict[str, Any], rob_dir: str) -> list[str]:
    """The map's section: what was run, the verdicts (``findings``), the per-cell table and the figures."""
    g, f = data["grid"], data["findings"]
    lim = data["limits"]
    n_cells = f["cells"]
    prov = data.get("provenance")
    command = prov["command"] if isinstance(prov, dict) else "wamrt experiment --robustness --out DIR"
    lines = [
        "",
        "## Robustness map: where the SMC beats inverse dynamics",
        "",
        f"From `{command}` ({rob_dir}/robustness.json): "
        f"{n_cells} cells, every combination of the emulated arm's link masses and inertias scaled by "
        f"{_vals(g['link_scale'])}, its joint friction (Coulomb, static, viscous) by "
        f"{_vals(g['friction_scale'])}, a point payload at the tool of "
        f"{_vals(g['payload_kg'])} kg, and the nominal model both controllers are given "
        f"({', '.join(f'`{m}`' for m in g['models'])}: "
        + ", ".join(
            f"`{k}` = {v['nominal']} model, compensator {v['compensator']}"
            for k, v in data["model_kinds"].items()
        )
        + "). The errors are emulator settings; the controllers and the HOSM observer keep their nominal "
        f"model and never read the plant's. Each cell is an ensemble of {data['ensemble']} members (start "
        f"poses k x {data['offset_step_rad']:g} rad apart, as `--ensemble`), seed {data['seed']}, "
        f"{data['duration_s']:g} s at {data['rate_hz']:g} Hz, equal pairing. Figures are ensemble medians "
        "unless a range is given; x / z.",
        "",
        "What it says:",
        "",
    ]
    holds = f["claim_holds"]
    if holds:
        lines.append(
            f"- The paper's claim (SMC / ID I_e <= {lim['ratio']:g} on both axes, t >= 2 s) holds in "
            f"{len(holds)} of {n_cells} cells: "
            + "; ".join(f"`{p['model']}` {_cell_name(p)}" for p in holds)
            + "."
        )
    else:
        lines.append(
            f"- The paper's claim (SMC / ID I_e <= {lim['ratio']:g} on both axes, t >= 2 s) holds in none of "
            f"the {n_cells} cells."
        )
    one = f["claim_holds_one_axis"]
    if one:
        lines.append(
            f"- On one axis only, in {len(one)} cells: "
            + "; ".join(f"`{p['model']}` {_cell_name(p)} ({p['axis']})" for p in one)
            + "."
        )
    for key, phase in (
        ("ratio_median_range", "t >= 2 s"),
        ("ratio_initial_median_range", "t < 2 s"),
        ("ratio_first_contact_median_range", "first 0.5 s of contact"),
    ):
        rng = f.get(key)
        if rng:
            lines.append(
                f"- Over the map the ratio's median ({phase}) runs {_g(rng[0][0])}-{_g(rng[0][1])} in x and "
                f"{_g(rng[1][0])}-{_g(rng[1][1])} in z."
            )
    for key, phase in (
        ("claim_holds_initial", "t < 2 s"),
        ("claim_holds_first_contact", "first 0.5 s of contact"),
    ):
        cells = f[key]
        lines.append(
            f"- In the initial phase ({phase}) the ratio is <= {lim['ratio']:g} on both axes in "
            f"{len(cells)} of {n_cells} cells"
            + (
                ": " + "; ".join(f"`{p['model']}` {_cell_name(p)}" for p in cells)
                if 0 < len(cells) <= 12
                else ""
            )
            + "."
        )
    lines.append(
        f"- The SMC keeps I_e (t >= 2 s) below {lim['smc_impedance_error_n']:g} N on both axes (ensemble "
        f"median, no member diverged) in {f['smc_below_2n_cells']} of {n_cells} cells (in every member: "
        f"{f.get('smc_below_2n_cells_every_member', '?')}). Along each error axis (the others error-free):"
    )
    for model, along in f["smc_below_2n_along_axes"].items():
        lines.append("  " + _limits_line(model, along))
    big = f["smc_below_2n_largest_error"]
    if big:
        lines.append(
            f"- The largest model error at which it still does: `{big['model']}` with {_cell_name(big)} "
            f"(error size {_g(f['smc_below_2n_largest_error_size'])}: the largest of |link scale - 1|, "
            "friction factor - 1, payload / forearm mass)."
        )
    for name, label in (("id", "The inverse-dynamics controller"), ("smc", "The SMC")):
        bad, unstable = f["diverged"][name], f.get("unstable", {}).get(name, [])
        if not unstable:
            lines.append(
                f"- {label} went unstable in no cell (no NaN, no joint above the 3 rad/s velocity fault, no "
                f"I_e above {lim['ie_diverged_n']:g} N)."
            )
        else:
            lines.append(
                f"- {label} went unstable in {len(unstable)} cells: "
                + "; ".join(f"`{p['model']}` {_cell_name(p)} ({', '.join(p['reasons'])})" for p in unstable)
                + "."
            )
        stops = [p for p in bad if any("at its stop" in r for r in p["reasons"])]
        if stops:
            lines.append(f"- {label} ran a joint into its stop in {len(stops)} cells: " + _by_payload(stops))
    lines += ["", why(data), ""]
    lines += [
        "| model | links | friction | payload (kg) | SMC / ID, t >= 2 s, median (min-max) "
        "| SMC / ID, t < 2 s | SMC I_e (N) | ID I_e (N) | SMC force-estimate error (N) "
        "| ID force-estimate error (N) | diverged SMC / ID |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in data["cells"]:
        p = c["params"]
        smc, idc = c["smc"], c["id"]
        lines.append(
            f"| {p['model']} | {p['link_scale']:g} | {p['friction_scale']:g} | {p['payload_kg']:g} | "
            f"{_spread(c['ratio'])} | {_pair(c['ratio_initial']['median'])} | "
            f"{_pair(smc['impedance_error_rms']['median'])} | "
            f"{_pair(idc['impedance_error_rms']['median'])} | "
            f"{_pair(smc['force_estimate_rms_error']['median'])} | "
            f"{_pair(idc['force_estimate_rms_error']['median'])} | "
            f"{smc['diverged']} / {idc['diverged']} |"
        )
    lines += ["", "Figures:", ""]
    for fig_id, name in data.get("plots", {}).items():
        lines.append(f"- {fig_id}: ![{fig_id}]({rob_dir}/{name})")
    return lines


def _cells_median(cells: list[dict[str, Any]], ctrl: str, fig: str) -> list[float]:
    """Per axis, the median over ``cells`` of their ensemble medians of ``ctrl``'s ``fig`` (finite ones)."""
    out = []
    for axis in (0, 1):
        vals = [v for c in cells if math.isfinite(v := float(c[ctrl][fig]["median"][axis]))]
        out.append(statistics.median(vals) if vals else math.nan)
    return out


def _at_stop(cells: list[dict[str, Any]], ctrl: str) -> int:
    """Cells where some member of ``ctrl`` ended with a joint at its stop."""
    return sum(1 for c in cells if any("at its stop" in r for r in c[ctrl]["diverged_reasons"]))


def _failed_calibrations(cells: list[dict[str, Any]]) -> int:
    return sum(
        1 for c in cells if any(r.startswith("calibration failed") for r in c["smc"]["diverged_reasons"])
    )


def calibration_figures(off: dict[str, Any], on: dict[str, Any]) -> list[dict[str, Any]]:
    """Per payload of the map, the uncalibrated map ``off`` beside the calibrated one ``on`` (the same
    grid): the cells where a joint came to rest at its stop (SMC, ID), and the medians over the payload's
    cells of the SMC's and the ID's I_e and of the SMC's force-estimate error (x, z; N). ValueError when
    the maps' grids, ensembles or durations differ, or ``on`` is not calibrated."""
    for key in ("grid", "ensemble", "duration_s", "rate_hz", "seed"):
        if off[key] != on[key]:
            raise ValueError(f"the two maps differ in {key}: {off[key]!r} and {on[key]!r}")
    if off.get("gravity_calibration") or not on.get("gravity_calibration"):
        raise ValueError("the first map must be without the gravity calibration and the second with it")
    rows = []
    for payload in off["grid"]["payload_kg"]:
        row: dict[str, Any] = {"payload_kg": payload}
        for name, data in (("off", off), ("on", on)):
            cells = [c for c in data["cells"] if c["params"]["payload_kg"] == payload]
            row[name] = {
                "cells": len(cells),
                "smc_at_stop": _at_stop(cells, "smc"),
                "id_at_stop": _at_stop(cells, "id"),
                "smc_ie": _cells_median(cells, "smc", "impedance_error_rms"),
                "id_ie": _cells_median(cells, "id", "impedance_error_rms"),
                "smc_fe": _cells_median(cells, "smc", "force_estimate_rms_error"),
                "failed": _failed_calibrations(cells),
            }
        rows.append(row)
    return rows


def calibration_section(off: dict[str, Any], on: dict[str, Any], rob_dir: str) -> list[str]:
    """The section on the map with the gravity calibration (``on``, in ``rob_dir``) beside the map without it
    (``off``): :func:`calibration_figures` as a table, and the two maps' verdicts."""
    prov = on.get("provenance")
    command = (
        prov["command"] if isinstance(prov, dict) else "wamrt experiment --robustness --calibrate --out DIR"
    )
    fo, fn = off["findings"], on["findings"]
    rows = calibration_figures(off, on)
    failed = sum(r["on"]["failed"] for r in rows)
    lines = [
        "",
        "### The map with the gravity calibration",
        "",
        f"From `{command}` ({rob_dir}/robustness.json): the same {fn['cells']} cells, members and seed, but "
        "before its runs each cell's plant gets the calibration procedure of `wamrt calibrate --lockstep` "
        "(the daemon's cycle on the cell's nominal model holds the arm at the calibration poses, and the "
        "fitted first moments replace the model's gravity for both controllers and the observer), as an "
        "operator calibrates after fitting a tool. The calibration measures gravity only: the payload's "
        "mass in the arm's inertia and the links' scaled inertia stay unknown to the controllers. "
        f"Calibrations that failed: {failed} of {fn['cells']} cells.",
        "",
        "| payload (kg) | calibration failed | cells with a joint at its stop, SMC / ID: without -> with "
        "| SMC I_e (N): without -> with | ID I_e (N): without -> with "
        "| SMC force-estimate error (N): without -> with |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        a, b = r["off"], r["on"]
        lines.append(
            f"| {r['payload_kg']:g} | {b['failed']} of {b['cells']} | "
            f"{a['smc_at_stop']} / {a['id_at_stop']} -> {b['smc_at_stop']} / {b['id_at_stop']} "
            f"of {a['cells']} | "
            f"{_pair(a['smc_ie'])} -> {_pair(b['smc_ie'])} | "
            f"{_pair(a['id_ie'])} -> {_pair(b['id_ie'])} | {_pair(a['smc_fe'])} -> {_pair(b['smc_fe'])} |"
        )
    lim = on["limits"]
    lines += [
        "",
        "I_e and the force-estimate error are medians over the payload's cells of each cell's ensemble "
        "median (t >= 2 s), x / z; with the calibration, over the cells it calibrated (a cell whose "
        "calibration failed has no runs: the daemon stopped the arm during the procedure, and the reason is "
        "in the JSON).",
        "",
        f"- The paper's claim (SMC / ID I_e <= {lim['ratio']:g} on both axes) holds in "
        f"{len(fn['claim_holds'])} of {fn['cells']} cells with the calibration ({len(fo['claim_holds'])} "
        f"without), on one axis in {len(fn['claim_holds_one_axis'])} ({len(fo['claim_holds_one_axis'])}).",
        f"- The SMC keeps I_e below {lim['smc_impedance_error_n']:g} N on both axes in "
        f"{fn['smc_below_2n_cells']} cells ({fo['smc_below_2n_cells']} without).",
        f"- Over the map the ratio's median runs {_g(fn['ratio_median_range'][0][0])}-"
        f"{_g(fn['ratio_median_range'][0][1])} in x and {_g(fn['ratio_median_range'][1][0])}-"
        f"{_g(fn['ratio_median_range'][1][1])} in z ({_g(fo['ratio_median_range'][0][0])}-"
        f"{_g(fo['ratio_median_range'][0][1])} and {_g(fo['ratio_median_range'][1][0])}-"
        f"{_g(fo['ratio_median_range'][1][1])} without).",
        "",
        "Figures:",
        "",
    ]
    for fig_id, name in on.get("plots", {}).items():
        lines.append(f"- {fig_id}: ![{fig_id}]({rob_dir}/{name})")
    return lines
