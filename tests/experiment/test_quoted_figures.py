"""The README's headline comparison quotes the stored results, not numbers typed in by hand: each figure of
its table is formatted from ``docs/results/summary.json`` (the default comparison and its ensemble) and
``docs/results/paper/summary.json`` (the paper's pairing) and must appear in the README as printed. When the
results are regenerated, this fails until the README says what they say."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wamrt.experiment.headline_table import ranged as _ranged
from wamrt.experiment.quoting import pair as _pair

ROOT = Path(__file__).resolve().parents[2]
README = (ROOT / "README.md").read_text()


def _load(rel: str) -> dict[str, Any]:
    return json.loads((ROOT / rel).read_text())


DEFAULT = _load("docs/results/summary.json")
PAPER = _load("docs/results/paper/summary.json")


def _quotes() -> list[tuple[str, str]]:
    """(what, the string the README must contain)."""
    d, e = DEFAULT["checks"], DEFAULT["ensemble"]["checks"]
    n = DEFAULT["ensemble"]["members"]
    p, pe = PAPER["checks"], PAPER["ensemble"]["checks"]
    pn = PAPER["ensemble"]["members"]
    ratio = "smc_vs_id_impedance_error_ratio"
    pos = "position_vs_smc_peak_force_x"
    pct = "force_estimate_error_pct_of_peak"
    vel = "velocity_error_vs_fd_ratio"
    chat = "implicit_vs_sign_chattering_ratio"
    gmo = "force_estimate_vs_gmo"
    wall = "wall_time_s"
    return [
        ("SMC / ID I_e ratio, default run", f"ratio {_pair(d[ratio]['value'], '.2f')}"),
        ("SMC / ID I_e ratio, ensemble", _ranged(e[ratio], ".2f", n)),
        ("SMC / ID, paper pairing, default run", f"ratio {_pair(p[ratio]['value'], '.2f')}"),
        ("SMC / ID, paper pairing, ensemble", _ranged(pe[ratio], ".2f", pn)),
        (
            "initial phase, default run",
            f"ratio {_pair(d[ratio + '_initial']['value'], '.2f')}, "
            f"{_pair(d[ratio + '_first_contact']['value'], '.2f')}",
        ),
        (
            "initial phase, ensemble",
            f"{_pair(e[ratio + '_initial']['median'], '.2f')}, "
            f"{_pair(e[ratio + '_first_contact']['median'], '.2f')}, "
            f"{e[ratio + '_initial']['passed']} of {n}",
        ),
        ("position / SMC peak force, default run", f"({d[pos]['value']:.1f}x)"),
        (
            "position / SMC peak force, ensemble",
            f"{e[pos]['median'][0]:.1f}x ({e[pos]['min'][0]:.1f}-{e[pos]['max'][0]:.1f}), "
            f"{e[pos]['passed']} of {n}",
        ),
        ("force error % of the peak, default run", f"| {_pair(d[pct]['value'], '.1f')} % |"),
        ("force error % of the peak, ensemble", _ranged(e[pct], ".1f", n, " %")),
        ("HOSM / FD velocity error, default run", f"| {_pair(d[vel]['value'], '.2f')} |"),
        ("HOSM / FD velocity error, ensemble", _ranged(e[vel], ".2f", n)),
        (
            "HOSM vs momentum observer, default run",
            f"{_pair(d[gmo]['value'], '.2f')} N vs {_pair(d[gmo]['baseline'], '.2f')} N",
        ),
        ("HOSM vs momentum observer, ensemble", f"| {e[gmo]['passed']} of {n} |"),
        ("chattering ratio, default run", f"({_pair(d[chat]['value'], '.3f')})"),
        ("chattering ratio, ensemble", f"{_pair(e[chat]['median'], '.2g')}, {e[chat]['passed']} of {n}"),
        ("wall time, default run", f"| {d[wall]['value']:.2f} s |"),
        (
            "wall time, ensemble",
            f"{e[wall]['median'][0]:.2f} s ({e[wall]['min'][0]:.2f}-{e[wall]['max'][0]:.2f}), "
            f"{e[wall]['passed']} of {n}",
        ),
    ]


@pytest.mark.parametrize(("what", "quoted"), _quotes(), ids=[w for w, _ in _quotes()])
def test_the_readme_quotes_the_stored_results(what: str, quoted: str) -> None:
    assert quoted in README, f"{what}: the README does not say {quoted!r} (docs/results says so)"


def test_a_figure_the_results_do_not_back_fails() -> None:
    """The check is not vacuous: the same figure one digit off is not in the README."""
    d = DEFAULT["checks"]["smc_vs_id_impedance_error_ratio"]["value"]
    off = f"ratio {d[0] + 0.01:.2f} / {d[1]:.2f}"
    assert off not in README


def test_the_readme_quotes_the_laws_table_as_stored() -> None:
    """The paper's laws beside the project's (``wamrt.experiment.laws_table``): every variant stored under
    docs/results is in the README row for row, and in docs/results/laws/README.md."""
    from wamrt.experiment.laws_table import VARIANTS, load_rows

    rows = load_rows(ROOT / "docs" / "results")
    assert len(rows) == len(VARIANTS), "a variant's comparison is missing from docs/results/laws"
    page = (ROOT / "docs" / "results" / "laws" / "README.md").read_text()
    results_page = (ROOT / "docs" / "results.md").read_text()
    for r in rows:
        assert r in README, f"the README's laws table lacks {r!r}"
        assert r in page
        assert r in results_page, f"docs/results.md's laws table lacks {r!r}"


def test_a_laws_row_is_the_ensembles_medians() -> None:
    from wamrt.experiment.laws_table import row

    med = {"median": [1.234, 5.678]}
    fig = {
        k: {"impedance_error_rms": med, "force_estimate_rms_error": med} for k in ("smc", "smc_sign", "id")
    }
    summary = {
        "ensemble": {"figures": fig, "members": 8},
        "smc": {"chattering_index": [0.1234, 0.5], "fault": ""},
        "smc_sign": {"chattering_index": [12.34, 4.0], "fault": "velocity"},
        "id": {"fault": ""},
        "position": {"fault": ""},
    }
    assert row("v", summary) == (
        "| v | 1.23 / 5.68 N | 1.23 / 5.68 N | 1.23 / 5.68 N | 1.23 / 5.68 N "
        "| 0.123 / 0.5 vs 12.3 / 4 | 8, 1 |"
    )


DESIGN = (ROOT / "docs" / "design.md").read_text()


def _compensation_quotes() -> list[tuple[str, str, str]]:
    """(what, page text, the string it must contain) from the shipped network's training report: the
    held-out RMS torque residuals the README's and the design notes' compensation tables quote."""
    rep = json.loads((ROOT / "wamrt" / "compensator" / "data" / "compensator.json").read_text())
    res = rep["training"]["held_out_rms_torque_residual"]
    mv, al = res["moving"], res["all"]

    def p3(v: list[float]) -> str:
        return _pair(v, ".3f")

    def lower(a: list[float], b: list[float]) -> str:
        return " / ".join(f"{100.0 * (1.0 - y / x):.0f}" for x, y in zip(a, b, strict=True))

    shipped = f"{p3(mv['identified'])} -> {p3(mv['identified_plus_network'])} N m"
    shipped_all = f"{p3(al['identified'])} -> {p3(al['identified_plus_network'])} N m"
    paper = f"{p3(mv['identified_coulomb'])} -> {p3(mv['identified_coulomb_plus_network'])} N m"
    paper_all = f"{p3(al['identified_coulomb'])} -> {p3(al['identified_coulomb_plus_network'])} N m"
    gain = f"{lower(mv['identified'], mv['identified_plus_network'])} % lower on moving samples"
    gain_all = f"{lower(al['identified'], al['identified_plus_network'])} % on all"
    datasheet = f"| datasheet | {p3(mv['datasheet'])} N m | {p3(al['datasheet'])} N m |"
    net = "identified_plus_network"
    below = " / ".join(
        f"{x / y:.1f}x" if i else f"{x / y:.1f}"
        for i, (x, y) in enumerate(zip(mv["datasheet"], mv["identified"], strict=True))
    )
    ideal = json.loads(
        (ROOT / "wamrt" / "compensator" / "data" / "ideal_plant" / "compensator.json").read_text()
    )
    ires = ideal["training"]["held_out_rms_torque_residual"]
    imv, ial = ires["moving"], ires["all"]

    def p4(v: list[float]) -> str:
        return _pair(v, ".4f")

    return [
        ("README: datasheet row", README, datasheet),
        ("README: shipped, moving", README, shipped),
        ("README: shipped, all", README, shipped_all),
        ("README: paper pairing, moving", README, paper),
        ("README: paper pairing, all", README, paper_all),
        ("README: the network's gain", README, gain),
        (
            "README: the network's gain, all samples",
            README,
            gain_all.replace(" / 0 % on all", " / 0 % on all"),
        ),
        (
            "README: the identified set against the datasheet",
            README,
            f"identified {below} below the datasheet",
        ),
        ("design: datasheet row", DESIGN, datasheet),
        ("design: the identified set against the datasheet", DESIGN, f"({below} below the datasheet)"),
        ("design: the network's gain", DESIGN, f"({lower(mv['identified'], mv[net])} % lower) |"),
        ("design: the network's gain, all", DESIGN, f"({lower(al['identified'], al[net])} % lower) |"),
        ("design: the plant's own set", DESIGN, f"| {p3(mv['plant'])} N m | {p3(al['plant'])} N m |"),
        ("design: ideal plant row", DESIGN, f"| {p3(imv['identified'])} N m | {p3(ial['identified'])} N m |"),
        ("README: ideal plant row", README, f"| {p4(imv['identified'])} -> {p4(imv[net])} N m |"),
        ("README: ideal plant's gain", README, f"| {lower(imv['identified'], imv[net])} % lower |"),
        ("design: identified", DESIGN, f"| identified (Stribeck) | {p3(mv['identified'])} N m"),
        ("design: + network", DESIGN, f"| identified + network | {p3(mv['identified_plus_network'])} N m"),
        *_ripple_quotes(p3, lower),
    ]


def _ripple_quotes(p3: Any, lower: Any) -> list[tuple[str, str, str]]:
    """The same for the ripple-head network (``compensator_ripple.json``, ``wamrt train --ripple``)."""
    rep = json.loads((ROOT / "wamrt" / "compensator" / "data" / "compensator_ripple.json").read_text())
    res = rep["training"]["held_out_rms_torque_residual"]
    mv, al = res["moving"], res["all"]
    net, base = "identified_plus_network", "identified"
    moving = f"{p3(mv[base])} -> {p3(mv[net])} N m"
    gain = f"{lower(mv[base], mv[net])} % lower on moving samples, {lower(al[base], al[net])} % on all"
    design = f"{p3(mv[net])} N m ({lower(mv[base], mv[net])} % lower) | {p3(al[net])} N m"
    return [
        ("README: ripple head, moving", README, moving),
        ("README: ripple head, all", README, f"{p3(al[base])} -> {p3(al[net])} N m"),
        ("README: ripple head's gain", README, gain),
        ("design: ripple head", DESIGN, design),
    ]


@pytest.mark.parametrize(
    ("what", "page", "quoted"), _compensation_quotes(), ids=[w for w, _, _ in _compensation_quotes()]
)
def test_the_compensation_tables_quote_the_shipped_network(what: str, page: str, quoted: str) -> None:
    assert quoted in page, f"{what}: not {quoted!r} (the shipped network's training report says so)"


def test_the_readme_quotes_the_ripple_heads_closed_loop_as_stored() -> None:
    """The closed-loop comparison with the ripple-head compensator: the README's figures are the stored
    ensemble's medians."""
    fig = json.loads((ROOT / "docs" / "results" / "compensator_ripple" / "summary.json").read_text())
    fig = fig["ensemble"]["figures"]
    text = " ".join(README.split())  # the README's line breaks fall anywhere
    assert f"SMC's I_e {_pair(fig['smc']['impedance_error_rms']['median'])} N" in text
    assert f"controller's {_pair(fig['id']['impedance_error_rms']['median'])} N" in text
    assert f"force-estimate error {_pair(fig['smc']['force_estimate_rms_error']['median'])}" in text
