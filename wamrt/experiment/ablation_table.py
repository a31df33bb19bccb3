"""Which part of the WAM-like plant moves the SMC / ID comparison: each effect turned off in turn, the model
re-identified on that plant, and the comparison run without a network (so that no model was fitted on
another plant). Stored in ``docs/results/plant_ablation/<folder>/`` (``scenario.toml``: the ``[emulator]``
changes from the default, none for ``wam/``; ``identified.json``; the comparison's ``summary.json``).

``python -m wamrt.experiment.ablation_table --run docs/results/plant_ablation`` runs, per folder F::

    wamrt identify --scenario F/scenario.toml --out F/identified.json
    wamrt experiment --compare --scenario F/scenario.toml --nominal F/identified.json --compensator none

(``wam/`` without ``--scenario``), keeps each comparison's ``summary.json`` and writes the folder's
``README.md``; without ``--run`` it only rewrites the README from what is stored.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

from wamrt.experiment import folder_page
from wamrt.experiment.quoting import pair

FOLDERS: tuple[tuple[str, str], ...] = (
    ("wam", "every effect (the default plant)"),
    ("cable", "without the cable drive (rigid, rotorless)"),
    ("kt_error", "without the torque-constant errors"),
    ("cogging_nm", "without the ripple"),
    ("load_friction", "without the load-dependent friction"),
    ("forearm_moment_scale", "without the forearm first-moment error"),
    ("bus_timing", "without the bus timing"),
    ("stiff", "cable 4x stiffer (damping 2x: the same damping ratio)"),
    ("soft", "cable 4x softer (damping / 2)"),
    ("ideal", "the ideal plant (every effect off)"),
)
"""(folder, what its plant is), in the table's order."""

WITHOUT_ONE = ("kt_error", "cogging_nm", "load_friction", "forearm_moment_scale", "bus_timing")
"""The folders with one of the drive train's smaller effects off (the README quotes their range)."""

RATIO = "smc_vs_id_impedance_error_ratio"


def load(root: Path) -> dict[str, dict[str, Any]]:
    """Each folder's stored comparison."""
    out: dict[str, dict[str, Any]] = {}
    for folder, _ in FOLDERS:
        summary: dict[str, Any] = json.loads((root / folder / "summary.json").read_text())
        out[folder] = summary
    return out


def row(folder: str, label: str, s: dict[str, Any]) -> str:
    smc, idc = s["smc"], s["id"]
    return (
        f"| {label} | `{folder}/` | {pair(s['checks'][RATIO]['value'])} "
        f"| {pair(smc['impedance_error_rms'])} vs {pair(idc['impedance_error_rms'])} "
        f"| {pair(smc['force_estimate_rms_error'])} vs {pair(idc['force_estimate_rms_error'])} |"
    )


def render(root: Path) -> str:
    """The table (with a trailing newline)."""
    runs = load(root)
    lines = [
        "| plant | folder | SMC / ID I_e ratio | I_e, SMC vs ID | force-estimate error, SMC vs ID |",
        "|---|---|---|---|---|",
    ]
    lines += [row(folder, label, runs[folder]) for folder, label in FOLDERS]
    return "\n".join(lines) + "\n"


def without_one_range(root: Path) -> tuple[list[float], list[float]]:
    """Per axis, the smallest and the largest ratio over :data:`WITHOUT_ONE`."""
    runs = load(root)
    vals = [runs[f]["checks"][RATIO]["value"] for f in WITHOUT_ONE]
    return [min(v[a] for v in vals) for a in (0, 1)], [max(v[a] for v in vals) for a in (0, 1)]


def readme(root: Path) -> str:
    """The folder's README: what was run, how, and the table."""
    prov = load(root)["wam"].get("provenance", {})
    made = (
        f"{prov.get('date', '')[:10]} at commit {prov.get('commit', '')[:7]}" if prov else "(no provenance)"
    )
    return (
        "# Which part of the WAM-like plant moves the SMC / ID comparison\n\n"
        "Single runs (member 0), each plant re-identified on itself and run without a network, so that no "
        "model was\nfitted on another plant. Per folder: `scenario.toml` (the `[emulator]` changes from the "
        "default; none for\n`wam/`), `identified.json` and the comparison's `summary.json` (each with its "
        f"provenance). Made {made}\nby `python -m wamrt.experiment.ablation_table --run "
        "docs/results/plant_ablation`, which runs, per folder F:\n\n"
        "    wamrt identify --scenario F/scenario.toml --out F/identified.json\n"
        "    wamrt experiment --compare --scenario F/scenario.toml --nominal F/identified.json "
        "--compensator none --out OUT\n\n"
        "(`wam/`: the same without `--scenario`.) Figures x / z, N.\n\n" + render(root)
    )


def regenerate(root: Path, wamrt: str = "wamrt") -> None:
    """Identify and compare every folder's plant (the commands of the module's docstring)."""
    for folder, _ in FOLDERS:
        d = root / folder
        scenario = ["--scenario", str(d / "scenario.toml")] if (d / "scenario.toml").exists() else []
        ident = d / "identified.json"
        subprocess.run([wamrt, "identify", *scenario, "--out", str(ident)], check=True)
        compare = ["experiment", "--compare", *scenario, "--nominal", str(ident), "--compensator", "none"]
        with tempfile.TemporaryDirectory() as tmp:
            subprocess.run([wamrt, *compare, "--out", tmp], check=True)
            shutil.copy(Path(tmp) / "summary.json", d / "summary.json")


def main(argv: list[str] | None = None) -> int:
    return folder_page.main("wamrt.experiment.ablation_table", argv, regenerate, readme, render)


if __name__ == "__main__":
    raise SystemExit(main())
