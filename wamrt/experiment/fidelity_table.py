"""The live-against-lock-step table the README quotes, rendered from a stored ``wamrt fidelity --repeat N
--ensemble M --out DIR`` result (``DIR/fidelity.json``), so that the page says what the run said.

``python -m wamrt.experiment.fidelity_table docs/results/fidelity/fidelity.json`` prints it."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from wamrt.experiment.fidelity import WIDEN
from wamrt.experiment.quoting import pair
from wamrt.stall_monitor import IRREGULAR_STALL_MARGIN_S, IRREGULAR_STALL_MIN_S

UNIT = " rad/s"

ROWS: tuple[tuple[str, str, str, str], ...] = (
    ("force_error_contact_rms", "force-estimate RMS error in contact", ".2f", " N"),
    ("impedance_error_truth_contact_rms", "I_e from ground truth in contact, RMS", ".2f", " N"),
    ("impedance_error_est_contact_rms", "I_e from the estimates in contact, RMS", ".2f", " N"),
    ("velocity_error_rms", "velocity estimate RMS error", ".4f", " rad/s"),
    ("velocity_error_regular_rms", "the same, away from held or late cycles (50 ms after one)", ".4f", UNIT),
    ("free_force_rms", "estimated force in free space, RMS (true force 0)", ".2f", " N"),
    ("free_speed_excess_max", "free space: joint speed above the reference's, max", ".3f", " rad/s"),
    ("contact_force_peak", "peak contact force", ".1f", " N"),
    ("paper_start_s", "the approach's end (s since activation)", ".3f", " s"),
)
"""(key, label, format, unit) of the figures' rows, in the table's order."""


def _range(r: list[Any] | None, fmt: str) -> str:
    """A scalar's ``[min, max]`` as ' (a-b)', a pair's ``[[min, max], [min, max]]`` as ' (a-b / c-d)'; ''
    without a range."""
    if r is None:
        return ""
    axes = r if isinstance(r[0], list) else [r]
    return " (" + " / ".join(f"{format(lo, fmt)}-{format(hi, fmt)}" for lo, hi in axes) + ")"


def irregular_pct(live: dict[str, Any], res: dict[str, Any]) -> float:
    """Incomplete (held) plus late cycles, % of the run's control cycles (duration x rate)."""
    return 100.0 * (live["incomplete_cycles"] + live["late_cycles"]) / (res["duration_s"] * res["rate_hz"])


def ratio_span(res: dict[str, Any]) -> tuple[float, float]:
    """The smallest and the largest live / lock-step ratio of the medians over every figure and axis."""
    vals: list[float] = []
    for v in res["ratio"].values():
        vals += v if isinstance(v, list) else [v]
    return min(vals), max(vals)


def faults_text(res: dict[str, Any]) -> str:
    """'none', or 'k of N runs: <each fault as the command named it>'."""
    runs = res.get("live_faults", [])
    hit = [f for run in runs for f in run]
    if not hit:
        return "none"
    n = sum(1 for run in runs if run)
    return f"{n} of {len(runs)} runs: " + "; ".join(hit)


def render(res: dict[str, Any]) -> str:
    """The Markdown table (with a trailing newline) of a ``--repeat`` result."""
    reps, members = res["live_runs"], res["lockstep_members"]
    live, lock = res["live"], res["lockstep"]
    lr, kr = res.get("live_range", {}), res.get("lockstep_range", {})
    out, ratio = res.get("live_outside", {}), res["ratio"]
    lines = [
        f"| figure | live: median of {reps} (range) | lock-step: median of {members} (range) "
        "| live / lock-step | live runs outside |",
        "|---|---|---|---|---|",
    ]
    for key, label, fmt, unit in ROWS:
        a = pair(live[key], fmt) + unit + _range(lr.get(key), fmt)
        b = pair(lock[key], fmt) + unit + _range(kr.get(key), fmt)
        r = pair(ratio[key], ".2f") if key in ratio else ""
        o = f"{out[key]} of {reps}" if key in out else ""
        lines.append("|" + "|".join(f" {c} " if c else " " for c in (label, a, b, r, o)) + "|")
    cycles = res["duration_s"] * res["rate_hz"]
    stalls = (
        f"; {live['irregular_in_stalls']:g} of them near a stall of the machine"
        if "irregular_in_stalls" in live
        else ""
    )
    lines.append(
        f"| incomplete / late cycles, missed releases (median of the live runs, of {cycles:,.0f} cycles) "
        f"| {live['incomplete_cycles']:g} / {live['late_cycles']:g}, {live['overruns']:g} "
        f"({irregular_pct(live, res):.2f} %{stalls}) "
        f"| {lock['incomplete_cycles']:g} / {lock['late_cycles']:g} | | |"
    )
    lines.append(f"| faults | {faults_text(res)} | none | | |")
    return "\n".join(lines) + "\n"


def outside_line(res: dict[str, Any]) -> str:
    """Which figures had live runs outside the lock-step range widened by ``WIDEN``, and how many."""
    out, reps = res.get("live_outside", {}), res["live_runs"]
    parts = [f"{label} {out[key]} of {reps}" for key, label, _, _ in ROWS if out.get(key)]
    if not parts:
        return f"No live run outside the lock-step range widened by {WIDEN:g}x"
    return f"Live runs outside the lock-step range widened by {WIDEN:g}x: " + "; ".join(parts)


def stalls_line(res: dict[str, Any]) -> str:
    """How many of the live runs' incomplete and late cycles came near a stall of the machine (medians)."""
    live = res["live"]
    if "irregular_in_stalls" not in live:
        return ""
    n = live["incomplete_cycles"] + live["late_cycles"]
    held = f", {live['incomplete_other']:g} of those incomplete" if "incomplete_other" in live else ""
    return (
        f"Of the incomplete and late cycles (median {n:g} per run), {live['irregular_in_stalls']:g} came "
        "within "
        f"{1e3 * IRREGULAR_STALL_MARGIN_S:g} ms of a stall of the whole machine of at least "
        f"{1e6 * IRREGULAR_STALL_MIN_S:g} us and {live['irregular_other']:g} with none near{held} (medians)"
    )


def summary_line(res: dict[str, Any]) -> str:
    """The sentence the pages quote beside the table."""
    lo, hi = ratio_span(res)
    every = "Every" if 1.0 / WIDEN <= lo and hi <= WIDEN else "Not every"
    n = sum(1 for run in res.get("live_faults", []) if run)
    return (
        f"{every} median within {WIDEN:g}x of the lock-step's ({lo:.2f}-{hi:.2f}); "
        f"{n} faulted live run{'s' if n != 1 else ''} of {res['live_runs']}; held plus late cycles "
        f"{irregular_pct(res['live'], res):.2f} % (median of the live runs)"
    )


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m wamrt.experiment.fidelity_table DIR/fidelity.json", file=sys.stderr)
        return 2
    try:
        res = json.loads(Path(args[0]).read_text())
        lines = [summary_line(res), outside_line(res), stalls_line(res)]
        text = render(res) + "\n" + ". ".join(x for x in lines if x) + "."
    except (OSError, ValueError, KeyError) as e:
        print(f"fidelity_table: cannot render {args[0]}: {e!r}", file=sys.stderr)
        return 2
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
