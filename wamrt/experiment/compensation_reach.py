"""What a compensator of (q, qd, qdd) can reach on the WAM-like plant, and what stops it: the network
trained in a few variants (the paper's 6-8-2, with the ripple head, 64 hidden units) on the default plant
and on the same plant with its cable drive made rigid, each against the model identified on that plant.
Stored in ``docs/results/compensation_reach/<folder>/network.json`` (the weights with the training report
and its provenance).

``python -m wamrt.experiment.compensation_reach --run docs/results/compensation_reach`` runs, per folder,
the ``wamrt train`` command of :data:`VARIANTS` (the rigid-drive plant's scenario and identified set are the
plant ablation's, ``docs/results/plant_ablation/cable/``) and writes the folder's ``README.md``; without
``--run`` it only rewrites the README from what is stored.
"""

from __future__ import annotations

import json
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wamrt.experiment import folder_page
from wamrt.experiment.quoting import pair

STORED = "docs/results/compensation_reach"
"""Where the set is stored (the README's commands name it)."""
RIGID_DRIVE = "docs/results/plant_ablation/cable"
"""The plant ablation's folder of the default plant without its cable drive (scenario and identified set)."""


@dataclass(frozen=True, slots=True)
class Variant:
    folder: str
    plant: str
    network: str
    args: tuple[str, ...]
    """``wamrt train`` options besides ``--out``."""


_RIGID = ("--scenario", f"{RIGID_DRIVE}/scenario.toml", "--identified", f"{RIGID_DRIVE}/identified.json")

VARIANTS: tuple[Variant, ...] = (
    Variant("paper", "default (WAM-like)", "the paper's 6-8-2", ()),
    Variant("wide", "default (WAM-like)", "64 hidden units", ("--hidden", "64")),
    Variant("ripple", "default (WAM-like)", "6-8-2 + ripple head", ("--ripple",)),
    Variant(
        "wide_ripple", "default (WAM-like)", "64 hidden units + ripple head", ("--hidden", "64", "--ripple")
    ),
    Variant("rigid_paper", "default, cable drive rigid", "the paper's 6-8-2", _RIGID),
    Variant("rigid_ripple", "default, cable drive rigid", "6-8-2 + ripple head", (*_RIGID, "--ripple")),
)
"""The variants, in the table's order."""


def load(root: Path) -> dict[str, dict[str, Any]]:
    """Each folder's training report (``training`` of its network file)."""
    out: dict[str, dict[str, Any]] = {}
    for v in VARIANTS:
        training: dict[str, Any] = json.loads((root / v.folder / "network.json").read_text())["training"]
        out[v.folder] = training
    return out


def reductions(training: dict[str, Any], subset: str) -> list[float]:
    """Per joint, 1 - RMS(identified + network) / RMS(identified) on ``subset`` (``moving`` or ``all``)."""
    r = training["held_out_rms_torque_residual"][subset]
    return [1.0 - r["identified_plus_network"][i] / r["identified"][i] for i in range(2)]


def percent(x: float) -> str:
    """``x`` (a fraction) in whole per cent, with no "-0"."""
    s = f"{100 * x:.0f}"
    return "0" if s == "-0" else s


def _pct(v: list[float]) -> str:
    return f"{percent(v[0])} / {percent(v[1])} %"


def row(v: Variant, t: dict[str, Any]) -> str:
    mv = t["held_out_rms_torque_residual"]["moving"]
    return (
        f"| {v.plant} | {v.network} | `{v.folder}/` | {pair(mv['identified'], '.3f')} -> "
        f"{pair(mv['identified_plus_network'], '.3f')} | {_pct(reductions(t, 'moving'))} "
        f"| {_pct(reductions(t, 'all'))} |"
    )


def render(root: Path) -> str:
    """The table (with a trailing newline)."""
    runs = load(root)
    lines = [
        "| plant | network | folder | identified -> + network, moving (N m) | lower, moving | lower, all |",
        "|---|---|---|---|---|---|",
    ]
    lines += [row(v, runs[v.folder]) for v in VARIANTS]
    return "\n".join(lines) + "\n"


def readme(root: Path) -> str:
    """The folder's README: what was run, how, and the table."""
    prov = load(root)["paper"].get("provenance", {})
    made = (
        f"{prov.get('date', '')[:10]} at commit {prov.get('commit', '')[:7]}" if prov else "(no provenance)"
    )
    commands = "\n".join(
        "    " + " ".join(("wamrt train", *v.args, "--out", f"{STORED}/{v.folder}/network.json"))
        for v in VARIANTS
    )
    return (
        "# What a compensator of (q, qd, qdd) reaches on the WAM-like plant\n\n"
        "Held-out excitation run, RMS torque residual per joint, q1 / q2, of the identified model alone and "
        "with the\nnetwork; `moving`: samples where the joint's estimated speed is at least 0.02 rad/s. "
        "Each folder's\n`network.json` holds the weights and the training report with its provenance. "
        f"Made {made} by\n`python -m wamrt.experiment.compensation_reach --run {STORED}`, which runs:\n\n"
        f"{commands}\n\n"
        f"The rigid-drive plant and its identified set are the plant ablation's (`{RIGID_DRIVE}/`).\n\n"
        + render(root)
    )


def regenerate(root: Path, wamrt: str = "wamrt") -> None:
    """Train every variant (the commands of the README)."""
    for v in VARIANTS:
        (root / v.folder).mkdir(parents=True, exist_ok=True)
        subprocess.run([wamrt, "train", *v.args, "--out", str(root / v.folder / "network.json")], check=True)


def main(argv: list[str] | None = None) -> int:
    return folder_page.main("wamrt.experiment.compensation_reach", argv, regenerate, readme, render)


if __name__ == "__main__":
    raise SystemExit(main())
