"""The paper's laws beside the project's: one table from the stored comparisons of each observer variant.

Each variant is a ``wamrt experiment --compare --ensemble N`` run (its ``summary.json``), which runs the
implicit SMC (the project's switching), the sign SMC (the paper's sign(s)), the inverse-dynamics impedance
controller and position control, all on that variant's observer:

- ``project``: the shipped defaults (bounded adaptation, implicit discretisation, implicit friction);
- ``observer_paper_law``: the gains adapted by Eqs. (12)-(14) as printed, the rest the default;
- ``paper_as_printed``: Eqs. (6)-(8) by forward Euler with sgn friction and Eqs. (12)-(14);
- ``smc_eq29``: the default observer, and both SMCs also cancel the observer's injection (Eq. 29);
- ``paper_as_printed_eq29``: both: the sign SMC run is then the paper's observer and controller as printed.

Figures are ensemble medians (x / z, N): RMS I_e from ground truth (t >= 2 s) per controller, the HOSM force
estimate's RMS error in the SMC run, and, from the default member, each SMC's chattering index (N m). Run
``python -m wamrt.experiment.laws_table docs/results`` after the comparisons to write
``docs/results/laws/README.md``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from wamrt.experiment.quoting import pair

VARIANTS: tuple[tuple[str, str, str], ...] = (
    ("project", "", "project defaults: bounded adaptation, implicit Euler, implicit friction"),
    ("observer_paper_law", "laws/observer_paper_law", "the paper's adaptation, Eqs. (12)-(14)"),
    (
        "paper_as_printed",
        "laws/paper_as_printed",
        "the paper's observer as printed: Eqs. (6)-(8) explicit, sgn, (12)-(14)",
    ),
    ("smc_eq29", "laws/smc_eq29", "project defaults, both SMCs with Eq. (29)'s injection terms"),
    (
        "paper_as_printed_eq29",
        "laws/paper_as_printed_eq29",
        "the paper's observer as printed and Eq. (29)'s terms: the sign SMC is the paper's whole law",
    ),
)
"""(name, folder under the results folder holding its summary.json, what it is)."""

HEADER = (
    "| observer, SMC | SMC (implicit) I_e | sign SMC I_e (the paper's law) | ID I_e "
    "| force estimate error (SMC run) | chattering (N m), implicit vs sign SMC | members, faults |"
)


def _faults(summary: dict[str, Any]) -> int:
    """Runs of the default member that ended in a fault."""
    return sum(1 for k in ("smc", "id", "position", "smc_sign") if summary.get(k, {}).get("fault"))


def row(label: str, summary: dict[str, Any]) -> str:
    """One variant's table row (ensemble medians; chattering from the default member)."""
    fig = summary["ensemble"]["figures"]
    n = summary["ensemble"]["members"]
    smc, sign = summary["smc"]["chattering_index"], summary["smc_sign"]["chattering_index"]
    chat = f"{pair(smc, '.3g')} vs {pair(sign, '.3g')}"
    return (
        f"| {label} | {pair(fig['smc']['impedance_error_rms']['median'])} N "
        f"| {pair(fig['smc_sign']['impedance_error_rms']['median'])} N "
        f"| {pair(fig['id']['impedance_error_rms']['median'])} N "
        f"| {pair(fig['smc']['force_estimate_rms_error']['median'])} N "
        f"| {chat} | {n}, {_faults(summary)} |"
    )


def load_rows(results: Path) -> list[str]:
    """The rows of every variant stored under ``results`` (a missing one, or a comparison without an
    ensemble, is left out)."""
    out = []
    for _name, folder, label in VARIANTS:
        path = results / folder / "summary.json"
        if path.exists():
            summary = json.loads(path.read_text())
            if "ensemble" in summary:
                out.append(row(label, summary))
    return out


def render(results: Path, rows: list[str] | None = None) -> str:
    """The table of ``rows`` (default: every variant stored under ``results``)."""
    rows = load_rows(results) if rows is None else rows
    return "\n".join([HEADER, "|---|---|---|---|---|---|---|", *rows]) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    results = Path(args[0] if args else "docs/results")
    out = results / "laws" / "README.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    text = (
        "# The paper's laws beside the project's\n\n"
        "Ensemble medians (x / z) of `wamrt experiment --compare --ensemble 8` on each observer variant\n"
        "(the scenarios `wamrt/scenarios/observer_paper_law.toml`, `paper_as_printed.toml`, `smc_eq29.toml`\n"
        "and `paper_as_printed_eq29.toml`; the first row is `docs/results` itself). Written by\n"
        "`python -m wamrt.experiment.laws_table docs/results`.\n\n" + render(results)
    )
    out.write_text(text)
    print(out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
