"""``docs/results.md`` generated from a comparison's ``summary.json`` (tables + figure links), with the
paper pairing (``paper/summary.json`` beside it, ``--pairing paper``) and the robustness map
(``robustness/robustness.json``, ``--robustness``) when those exist."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

COMMAND = "wamrt experiment --compare --out docs/results"

ROWS = (
    ("impedance_error_rms", "RMS I_e, ground truth, t >= 2 s (N)"),
    ("impedance_error_rms_est", "RMS I_e from estimates (N)"),
    ("force_peak", "peak contact force (N)"),
    ("force_estimate_rms_error", "force estimate RMS error (N)"),
    ("velocity_estimate_rms_error", "velocity estimate RMS error (rad/s)"),
    ("position_error_rms_free", "free-space tracking RMS error (m)"),
    ("chattering_index", "chattering index (N m)"),
    ("torque_rms", "RMS torque (N m)"),
)


def _fmt(v: Any) -> str:
    if isinstance(v, list):
        return " / ".join(f"{x:.4g}" for x in v)
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


COMPENSATION_MODELS = (
    ("datasheet", "datasheet (the nominal start)"),
    ("identified_coulomb", "identified, the paper's Eq. (1): Coulomb + viscous"),
    ("identified_coulomb_plus_network", "Eq. (1) + its network (the paper's pairing)"),
    ("identified", "identified with Stribeck (shipped)"),
    ("identified_plus_network", "shipped identified + shipped network"),
    ("plant", "the emulator's own model (floor)"),
)


def _compensation(rep: dict[str, Any], fig_dir: str = "", figures: tuple[str, ...] = ()) -> list[str]:
    """The held-out torque-residual table of ``wamrt train`` and its per-pairing reductions, and the Figs.
    4-5 traces when ``figures`` (file names in ``fig_dir``) exist."""
    sf = rep.get("stiction_fraction", [0.0, 0.0])
    lines = [
        "",
        "## Torque compensation (held-out excitation run, from `wamrt train`)",
        "",
        "RMS torque residual per joint, q1 / q2 (N m), against the measured torque smoothed like the "
        "derivative estimates. `moving`: samples where the joint's estimated speed is at least "
        f"{rep.get('stick_speed_rad_s', 0.02)} rad/s; `stiction`: the others ({100 * sf[0]:.1f} / "
        f"{100 * sf[1]:.1f} % of samples), where friction is a reaction torque no model of (q, qd, qdd) "
        "predicts. Regenerate with `wamrt train` (it writes the report into the network file).",
        "",
        "| model | moving | all | stiction |",
        "|---|---|---|---|",
    ]
    for key, label in COMPENSATION_MODELS:
        if key in rep.get("moving", {}):
            cells = " | ".join(_fmt(rep[sub][key]) for sub in ("moving", "all", "stiction"))
            lines.append(f"| {label} | {cells} |")
    comp = rep.get("compensation", {})
    if comp:
        lines += ["", "| network over | residual lower by (moving) | datasheet residual / this (moving) |"]
        lines.append("|---|---|---|")
        for base, c in comp.items():
            red = " / ".join(f"{100 * v:.1f} %" for v in c["reduction"])
            lines.append(f"| {base} | {red} | {_fmt(c['datasheet_ratio'])} |")
    if figures:
        lines += [
            "",
            "Figs. 4-5 (the paper's), held-out run: measured torque and each model's prediction, with the "
            "residuals (`wamrt train --plots docs/results`).",
            "",
        ]
        lines += [f"![{name}]({fig_dir}/{name})" for name in figures]
    return lines


def _plant(em: dict[str, Any]) -> str:
    """One sentence naming the emulated plant of a run's ``[emulator]`` table."""
    from wamrt.config import IDEAL_PLANT

    if em and all(em.get(k) in (v, list(v) if isinstance(v, tuple) else v) for k, v in IDEAL_PLANT.items()):
        return "Emulated arm: the ideal plant (rigid, the controllers' own model structure)."
    parts = []
    if em.get("cable", True):
        parts.append("cable drive with rotors (the encoders read the motor side)")
    if any(em.get("kt_error", ())):
        parts.append("torque-constant errors")
    if em.get("cogging_nm", 0.0):
        parts.append("torque ripple")
    if em.get("load_friction", 0.0):
        parts.append("load-dependent friction")
    if em.get("forearm_moment_scale", 1.0) != 1.0 or em.get("upper_arm_moment_scale", 1.0) != 1.0:
        parts.append("the arm's own first moments")
    if em.get("bus_timing", True):
        parts.append("a 1 Mbit/s CAN bus's timing")
    return "Emulated arm: the WAM-like plant (" + ", ".join(parts) + ")." if parts else ""


def render(summary: dict[str, Any], fig_dir: str, compensation_figures: tuple[str, ...] = ()) -> str:
    """The Markdown text for a summary whose figures live in ``fig_dir`` (relative to the document);
    ``compensation_figures``: the Figs. 4-5 files present there."""
    runs = [k for k, v in summary.items() if isinstance(v, dict) and "controller" in v]
    ens = summary.get("ensemble")
    prov = summary.get("provenance")
    if isinstance(prov, dict) and prov.get("command"):
        command = str(prov["command"])  # what made it
    else:
        command = f"{COMMAND} --ensemble {ens['members']}" if isinstance(ens, dict) else COMMAND
    lines = [
        "# Results: paper scenario, all controllers",
        "",
        f"Generated by `wamrt.experiment.results_doc.write_results_doc` from `{fig_dir}/summary.json`; "
        f"regenerate with `{command}`.",
        "",
    ]
    first = summary[runs[0]]
    lines += [
        f"Observer `{first['observer']}`, nominal model `{first['nominal_model']}`, compensator "
        f"`{first['compensator']}`, {first['duration_s']} s at {first['rate_hz']} Hz. Pairs are x / z "
        "(world) or q1 / q2 (joints).",
        "",
        _plant(first.get("scenario", {}).get("emulator", {})),
        "",
        "| metric | " + " | ".join(runs) + " |",
        "|---|" + "---|" * len(runs),
    ]
    for key, label in ROWS:
        lines.append(f"| {label} | " + " | ".join(_fmt(summary[r].get(key)) for r in runs) + " |")
    lines.append("| wall time (s) | " + " | ".join(_fmt(summary[r]["wall_time_s"]) for r in runs) + " |")
    lines += [
        "",
        "## Acceptance figures",
        "",
        "| check | value | limit / baseline | ok |",
        "|---|---|---|---|",
    ]
    for name, c in summary.get("checks", {}).items():
        lim = c.get("limit", c.get("baseline", ""))
        lines.append(f"| {name} | {_fmt(c['value'])} | {_fmt(lim)} | {'yes' if c['ok'] else 'NO'} |")
    if isinstance(ens, dict):
        lines += [
            "",
            f"## Spread over an ensemble of {ens['members']} runs",
            "",
            f"The same comparison with the plant started k x {ens['offset_step_rad']:g} rad off the "
            "scenario's "
            f"pose (k = 0 .. {ens['members'] - 1}; one encoder count is 8.5e-5 rad). The tables above are "
            "member 0.",
            "",
            "| check | median | min | max | limit / baseline | members passing |",
            "|---|---|---|---|---|---|",
        ]
        for name, e in ens["checks"].items():
            lim = e.get("limit")
            lines.append(
                f"| {name} | {_fmt(e['median'])} | {_fmt(e['min'])} | {_fmt(e['max'])} | "
                f"{_fmt(lim) if lim is not None else 'per member'} | {e['passed']} / {ens['members']} |"
            )
    base = first.get("observer_baselines", {})
    if base:
        lines += ["", f"## Observer baselines (shadow runs on the `{runs[0]}` data)", ""]
        lines += ["| observer | force RMS error (N) | velocity RMS error (rad/s) |", "|---|---|---|"]
        lines.append(
            f"| {first['observer']} | {_fmt(first['force_estimate_rms_error'])} | "
            f"{_fmt(first['velocity_estimate_rms_error'])} |"
        )
        for k, v in base.items():
            lines.append(
                f"| {k} | {_fmt(v['force_estimate_rms_error'])} | {_fmt(v['velocity_estimate_rms_error'])} |"
            )
    if isinstance(summary.get("compensation"), dict):
        lines += _compensation(summary["compensation"], fig_dir, compensation_figures)
    lines += ["", "## Figures", ""]
    for fig_id, f in summary.get("plots", {}).items():
        lines.append(f"- {fig_id}: ![{fig_id}]({fig_dir}/{f})")
    for r in runs:
        for fig_id, f in summary[r].get("plots", {}).items():
            lines.append(f"- {r} {fig_id}: [{f}]({fig_dir}/{r}/{f})")
    return "\n".join(lines) + "\n"


def laws_section(results: Path, rel: str) -> list[str]:
    """The paper's laws beside the project's (``wamrt.experiment.laws_table``) when a variant besides the
    project's is stored under ``results/laws``; else nothing."""
    from wamrt.experiment.laws_table import load_rows, render

    rows = load_rows(results) if (results / "laws").is_dir() else []
    if len(rows) < 2:
        return []
    return [
        "",
        "## The paper's laws beside the project's",
        "",
        "Ensemble medians (x / z) of `wamrt experiment --compare --ensemble 8` on each variant of the "
        "observer and the SMC (the scenarios in `wamrt/scenarios/`: `observer_paper_law`, "
        f"`paper_as_printed`, `smc_eq29`, `paper_as_printed_eq29`; each run's page beside it in `{rel}/`). "
        "The first row is this "
        "page's own comparison.",
        "",
        render(results, rows),
        "Why the project's defaults differ, and which of the paper's claims these reproduce: the README's "
        "\"The paper's laws beside the project's\".",
        "",
    ]


def results_page(summary_path: str | Path, out_md: str | Path) -> str:
    """The text of the page ``out_md`` from ``summary_path`` (figure links relative to the page), with the
    paper pairing's ``paper/summary.json``, the map's ``robustness/robustness.json`` and the calibrated map's
    ``robustness_calibrated/robustness.json`` beside it if present."""
    from wamrt.experiment.compensation_plots import FIGURES
    from wamrt.experiment.results_robustness import calibration_section, pairing_section, robustness_section

    summary_path = Path(summary_path)
    summary = json.loads(summary_path.read_text())
    rel = os.path.relpath(summary_path.parent, Path(out_md).parent)
    present = tuple(f for f in FIGURES if (summary_path.parent / f).exists())
    text = render(summary, rel, present)
    paper_path = summary_path.parent / "paper" / "summary.json"
    paper = json.loads(paper_path.read_text()) if paper_path.exists() else None
    extra = pairing_section(summary, paper, f"{rel}/paper")
    rob_path = summary_path.parent / "robustness" / "robustness.json"
    if rob_path.exists():
        rob = json.loads(rob_path.read_text())
        extra += robustness_section(rob, f"{rel}/robustness")
        cal_path = summary_path.parent / "robustness_calibrated" / "robustness.json"
        if cal_path.exists():
            extra += calibration_section(
                rob, json.loads(cal_path.read_text()), f"{rel}/robustness_calibrated"
            )
    extra += laws_section(summary_path.parent, f"{rel}/laws")
    # The pairing and map sections go before the per-run figure list.
    head, sep, figs = text.partition("\n## Figures\n")
    return head + "\n".join(extra) + "\n" + sep + figs if sep else text + "\n".join(extra) + "\n"


def write_results_doc(summary_path: str | Path, out_md: str | Path) -> Path:
    """Write ``out_md``: :func:`results_page`."""
    out = Path(out_md)
    out.write_text(results_page(summary_path, out))
    return out


IDEAL_PLANT_INTRO = """# Results on the ideal plant (the previous release's default)

Kept for one release beside [results.md](results.md), so that the change of plant can be seen: these
figures come from the emulated arm as the controllers' own rigid-body model sees it (no cable drive,
exact torque constants, no ripple, load-independent friction, the parameter set's gravity, no bus timing),
with the identified set and network fitted on that plant (`wamrt/compensator/data/ideal_plant/`), run on
today's loop (the daemon's cycle). The next paragraph names the command that made it; the same command
with `--pairing paper` makes `paper/`. No robustness map is kept for this plant: the map's model kinds are
the shipped (WAM-like) sets. The ideal plant's identified set and network predate the results' provenance
and today's `wamrt identify` (which fits the commanded torque, not the applied one), which gives another set
on this plant; they are kept as they were shipped.
"""
"""The ideal-plant page's opening: what the page is (no figures: those are the rendering's)."""


def ideal_plant_page(summary_path: str | Path, out_md: str | Path) -> str:
    """``docs/results_ideal_plant.md``: :data:`IDEAL_PLANT_INTRO`, then :func:`results_page` without its
    title."""
    page = results_page(summary_path, out_md)
    return IDEAL_PLANT_INTRO + "\n" + page.partition("\n")[2].lstrip("\n")
