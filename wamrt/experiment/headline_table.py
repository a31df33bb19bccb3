"""The README's headline table, rendered from the stored comparisons so that the page says what they say.

Inputs, each a ``wamrt experiment --compare --ensemble 16`` result (``summary.json``):

- ``docs/results/``: the default comparison (the WAM-like plant, both controllers on the identified model +
  network) and ``paper/`` (``--pairing paper``);
- ``docs/results/paper_timing/`` and its ``paper/``: the same with ``--scenario
  wamrt/scenarios/paper_timing.toml`` (VL2 2 m/s: the paper's own timing);
- ``docs/results_ideal_plant/`` and its ``paper/``: the ideal plant (``--scenario
  wamrt/scenarios/ideal_plant.toml`` with that plant's identified set and network).

``python -m wamrt.experiment.headline_table docs/results docs/results_ideal_plant`` prints the table; the
README carries it verbatim (``tests/experiment/test_quoted_figures.py``). Pairs are x / z (world axes) or
q1 / q2 (joints). A figure "met" is met by every member of the ensemble.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wamrt.experiment.quoting import pair

Summary = dict[str, Any]

RATIO = "smc_vs_id_impedance_error_ratio"
POSITION = "position_vs_smc_peak_force_x"
PCT = "force_estimate_error_pct_of_peak"
GMO = "force_estimate_vs_gmo"
VELOCITY = "velocity_error_vs_fd_ratio"
CHATTER = "implicit_vs_sign_chattering_ratio"
WALL = "wall_time_s"


@dataclass(frozen=True)
class Results:
    """The six comparisons the table quotes."""

    default: Summary
    paper: Summary
    timing: Summary
    timing_paper: Summary
    ideal: Summary
    ideal_paper: Summary

    @staticmethod
    def load(results: Path, ideal: Path) -> Results:
        def one(p: Path) -> Summary:
            return json.loads((p / "summary.json").read_text())

        return Results(
            one(results),
            one(results / "paper"),
            one(results / "paper_timing"),
            one(results / "paper_timing" / "paper"),
            one(ideal),
            one(ideal / "paper"),
        )


def ranged(c: dict[str, Any], fmt: str, members: int, unit: str = "") -> str:
    """An ensemble check: 'median (min-max per axis)[unit], passed of members'."""
    rng = " / ".join(f"{format(a, fmt)}-{format(b, fmt)}" for a, b in zip(c["min"], c["max"], strict=True))
    return f"{pair(c['median'], fmt)}{unit} ({rng}), {c['passed']} of {members}"


def _ens(s: Summary, key: str) -> dict[str, Any]:
    c: dict[str, Any] = s["ensemble"]["checks"][key]
    return c


def _members(s: Summary) -> int:
    n: int = s["ensemble"]["members"]
    return n


def _met(s: Summary, key: str) -> bool:
    return bool(_ens(s, key)["passed"] == _members(s))


def _verdict(s: Summary, key: str, note: str = "") -> str:
    word = "met" if _met(s, key) else "not met"
    return f"{word}: {note}" if note else word


def rows(r: Results) -> list[tuple[str, ...]]:
    """Each row's cells: figure, default run, ensemble, paper's timing, ideal plant, target, verdict."""
    d, p, t, tp, i, ip = r.default, r.paper, r.timing, r.timing_paper, r.ideal, r.ideal_paper
    n = _members(d)
    dc, pc = d["checks"], p["checks"]
    smc, idc = d["smc"], d["id"]
    out: list[tuple[str, ...]] = []

    worse = all(x > 1.0 for x in _ens(d, RATIO)["median"])
    out.append(
        (
            "RMS I_e (ground truth, t >= 2 s), SMC / inverse-dynamics impedance, both on the identified "
            "model + network",
            f"{pair(smc['impedance_error_rms'], '.2f')} N vs {pair(idc['impedance_error_rms'], '.2f')} N "
            f"(ratio {pair(dc[RATIO]['value'], '.2f')})",
            ranged(_ens(d, RATIO), ".2f", n),
            pair(_ens(t, RATIO)["median"], ".2f"),
            pair(_ens(i, RATIO)["median"], ".2f"),
            "ratio <= 0.5",
            _verdict(d, RATIO, "the SMC is the worse" if worse else ""),
        )
    )
    ideal_axes = [ax for ax, m in zip("xz", _ens(ip, RATIO)["median"], strict=True) if m <= 0.5]
    note = f"on the ideal plant the {' and '.join(ideal_axes)} median was within it" if ideal_axes else ""
    out.append(
        (
            "same, the paper's pairing (ID on the Eq. (1) model, no network)",
            f"ratio {pair(pc[RATIO]['value'], '.2f')}",
            ranged(_ens(p, RATIO), ".2f", _members(p)),
            pair(_ens(tp, RATIO)["median"], ".2f"),
            pair(_ens(ip, RATIO)["median"], ".2f"),
            "ratio <= 0.5",
            _verdict(p, RATIO, note),
        )
    )

    def initial(s: Summary) -> str:
        return (
            f"{pair(_ens(s, RATIO + '_initial')['median'], '.2f')}, "
            f"{pair(_ens(s, RATIO + '_first_contact')['median'], '.2f')}"
        )

    out.append(
        (
            "same, initial phase: t < 2 s / first 0.5 s of contact",
            f"ratio {pair(dc[RATIO + '_initial']['value'], '.2f')}, "
            f"{pair(dc[RATIO + '_first_contact']['value'], '.2f')}",
            f"{initial(d)}, {_ens(d, RATIO + '_initial')['passed']} of {n}",
            initial(t),
            initial(i),
            "ratio <= 0.5",
            _verdict(d, RATIO + "_initial"),
        )
    )
    e = _ens(d, POSITION)
    out.append(
        (
            "peak contact force, position control vs SMC",
            f"{d['position']['force_peak'][0]:.1f} N vs {smc['force_peak'][0]:.1f} N "
            f"({dc[POSITION]['value']:.1f}x)",
            f"{e['median'][0]:.1f}x ({e['min'][0]:.1f}-{e['max'][0]:.1f}), {e['passed']} of {n}",
            f"{_ens(t, POSITION)['median'][0]:.1f}x",
            f"{_ens(i, POSITION)['median'][0]:.1f}x",
            ">= 5x",
            _verdict(d, POSITION),
        )
    )
    fe = smc["force_estimate_rms_error"]
    axis = smc["force_estimate_rms_error_pct_of_axis_force"]
    exceeds = axis[1] > 100.0
    out.append(
        (
            "HOSM force estimate RMS error, from 0.2 s after contact, against each axis's own contact force "
            f"there (RMS {pair(smc['force_rms_settled'], '.2g')} N)",
            f"{pair(fe, '.2f')} N = {pair(axis, '.0f')} %",
            "",
            "",
            f"{pair(i['smc']['force_estimate_rms_error_pct_of_axis_force'], '.0f')} % (default run)",
            "",
            "the z estimate's error exceeds the z force it estimates" if exceeds else "",
        )
    )
    out.append(
        (
            f"same, against the steady normal force (median \\|f_x\\| {smc['force_normal_steady']:.1f} N)",
            f"{pair(smc['force_estimate_rms_error_pct_of_normal_force'], '.0f')} %",
            "",
            "",
            f"{pair(i['smc']['force_estimate_rms_error_pct_of_normal_force'], '.0f')} % (default run)",
            "",
            "",
        )
    )
    out.append(
        (
            f"same, as % of the first impact's peak ({smc['force_peak_norm']:.1f} N; the yardstick the "
            "acceptance check uses)",
            f"{pair(dc[PCT]['value'], '.1f')} %",
            ranged(_ens(d, PCT), ".1f", n, " %"),
            f"{pair(_ens(t, PCT)['median'], '.1f')} %",
            f"{pair(_ens(i, PCT)['median'], '.1f')} %",
            "<= 5 %",
            _verdict(d, PCT),
        )
    )
    out.append(
        (
            "HOSM vs momentum observer force error",
            f"{pair(dc[GMO]['value'], '.2f')} N vs {pair(dc[GMO]['baseline'], '.2f')} N",
            f"{_ens(d, GMO)['passed']} of {n}",
            f"{_ens(t, GMO)['passed']} of {_members(t)}",
            f"{_ens(i, GMO)['passed']} of {_members(i)}",
            "no worse",
            _verdict(d, GMO),
        )
    )
    out.append(
        (
            "HOSM vs finite-difference velocity error (q1 / q2)",
            pair(dc[VELOCITY]["value"], ".2f"),
            ranged(_ens(d, VELOCITY), ".2f", n),
            pair(_ens(t, VELOCITY)["median"], ".2f"),
            pair(_ens(i, VELOCITY)["median"], ".2f"),
            "<= 0.5x",
            _verdict(d, VELOCITY),
        )
    )
    out.append(
        (
            "chattering, implicit vs sign SMC",
            f"{pair(smc['chattering_index'], '.3f')} vs {pair(d['smc_sign']['chattering_index'], '.3g')} N m "
            f"({pair(dc[CHATTER]['value'], '.3f')})",
            f"{pair(_ens(d, CHATTER)['median'], '.2g')}, {_ens(d, CHATTER)['passed']} of {n}",
            pair(_ens(t, CHATTER)["median"], ".2g"),
            pair(_ens(i, CHATTER)["median"], ".2g"),
            "<= 0.2, I_e no worse",
            _verdict(d, CHATTER),
        )
    )
    mm = [1000.0 * x for x in smc["position_error_rms_free"]]
    mm_ideal = [1000.0 * x for x in i["smc"]["position_error_rms_free"]]
    out.append(
        (
            "free-space tracking RMS error, SMC",
            f"{pair(mm, '.2g')} mm",
            "",
            "",
            f"{pair(mm_ideal, '.2g')} mm (default run)",
            "",
            "the cable's stretch: the encoders read the motors" if min(mm) > 2.0 * max(mm_ideal) else "",
        )
    )
    e = _ens(d, WALL)
    out.append(
        (
            "wall time of a 10 s run at 500 Hz (lock-step, in process)",
            f"{dc[WALL]['value']:.2f} s",
            f"{e['median'][0]:.2f} s ({e['min'][0]:.2f}-{e['max'][0]:.2f}), {e['passed']} of {n}",
            "",
            f"{_ens(i, WALL)['median'][0]:.2f} s",
            "<= 5 s",
            _verdict(d, WALL),
        )
    )
    return out


HEADER = (
    "figure (x / z)",
    "WAM-like plant: default run",
    "ensemble of {n}: median (range), runs passing",
    "paper's timing: median",
    "ideal plant (previous default): ensemble median",
    "target",
    "",
)


def _line(cells: tuple[str, ...]) -> str:
    return "|" + "|".join(f" {c} " if c else " " for c in cells) + "|"


def render(r: Results) -> str:
    """The Markdown table, with a trailing newline."""
    head = tuple(h.format(n=_members(r.default)) for h in HEADER)
    lines = [_line(head), "|" + "---|" * len(head)]
    lines += [_line(row) for row in rows(r)]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 2:
        print("usage: python -m wamrt.experiment.headline_table RESULTS IDEAL_RESULTS", file=sys.stderr)
        return 2
    try:
        table = render(Results.load(Path(args[0]), Path(args[1])))
    except (OSError, ValueError, KeyError) as e:
        print(f"headline_table: cannot render from {args[0]} and {args[1]}: {e!r}", file=sys.stderr)
        return 2
    print(table, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
