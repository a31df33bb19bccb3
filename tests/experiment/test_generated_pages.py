"""The pages say what the stored results say: each page or table below is rendered from ``docs/results*``
by the module that wrote it, and the committed text must be that rendering. Regenerate a result without its
page and ``make test`` fails here; edit a figure by hand and it fails too."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wamrt.experiment import ablation_table, compensation_reach, fidelity_table, headline_table
from wamrt.experiment.quoting import pair
from wamrt.experiment.results_doc import ideal_plant_page, results_page
from wamrt.experiment.results_robustness import calibration_figures

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
README = (ROOT / "README.md").read_text()
README_TEXT = " ".join(README.split())
"""The README's prose with its line breaks as spaces (they fall anywhere)."""
RESULTS = DOCS / "results"


def _json(p: Path) -> dict[str, Any]:
    d: dict[str, Any] = json.loads(p.read_text())
    return d


def test_the_results_page_is_the_stored_results_rendered() -> None:
    page = (DOCS / "results.md").read_text()
    assert page == results_page(RESULTS / "summary.json", DOCS / "results.md"), (
        "docs/results.md differs from docs/results rendered: run "
        "python -c 'from wamrt.experiment.results_doc import write_results_doc as w; "
        'w("docs/results/summary.json", "docs/results.md")\''
    )


def test_the_ideal_plant_page_is_its_stored_results_rendered() -> None:
    out = DOCS / "results_ideal_plant.md"
    assert out.read_text() == ideal_plant_page(DOCS / "results_ideal_plant" / "summary.json", out), (
        "docs/results_ideal_plant.md differs from its rendering (the comparison's command writes the generic "
        "page): write wamrt.experiment.results_doc.ideal_plant_page's text to it"
    )


def test_the_readme_headline_table_is_the_stored_comparisons_rendered() -> None:
    table = headline_table.render(headline_table.Results.load(RESULTS, DOCS / "results_ideal_plant"))
    assert table in README, "python -m wamrt.experiment.headline_table docs/results docs/results_ideal_plant"


def test_the_headline_verdicts_follow_the_members() -> None:
    """A figure is 'met' only when every member of the ensemble passes: one failing member turns it."""
    r = headline_table.Results.load(RESULTS, DOCS / "results_ideal_plant")
    pos = r.default["ensemble"]["checks"][headline_table.POSITION]
    assert pos["passed"] == r.default["ensemble"]["members"]
    row = next(x for x in headline_table.rows(r) if x[0].startswith("peak contact force"))
    assert row[-1] == "met"
    pos["passed"] -= 1
    row = next(x for x in headline_table.rows(r) if x[0].startswith("peak contact force"))
    assert row[-1] == "not met"


FIDELITY = RESULTS / "fidelity" / "fidelity.json"


def test_the_readme_fidelity_table_is_the_stored_run_rendered() -> None:
    res, prev = _json(FIDELITY), _json(FIDELITY.parent / "previous" / "fidelity.json")
    for r in (res, prev):
        assert r["provenance"]["commit"] and not r["provenance"]["dirty"], "a stored run from a clean tree"
    assert fidelity_table.render(res) in README, "python -m wamrt.experiment.fidelity_table " + str(FIDELITY)
    assert res["provenance"]["command"] in README
    lr = res["live_range"]
    for quoted in (
        fidelity_table.summary_line(res),
        fidelity_table.outside_line(res),
        fidelity_table.stalls_line(res),
        fidelity_table.summary_line(prev),
        fidelity_table.outside_line(prev),
        f"incomplete cycles ({lr['incomplete_cycles'][0]:.0f}-{lr['incomplete_cycles'][1]:.0f} in 40 s",
        "the lock-step estimate is "
        + " / ".join(f"{x:.2f}" for x in res["lockstep"]["free_force_rms"])
        + " N RMS",
    ):
        assert quoted in README_TEXT, f"the README does not say {quoted!r} ({FIDELITY.name} does)"
    faults = [f for run in res["live_faults"] for f in run]
    if "Every fault followed a stall of the whole machine" in README_TEXT:
        assert faults and all("stall of the machine" in f for f in faults), faults


def test_the_plant_ablation_page_is_its_stored_runs_rendered() -> None:
    root = RESULTS / "plant_ablation"
    assert (root / "README.md").read_text() == ablation_table.readme(root)
    for folder, _ in ablation_table.FOLDERS:
        assert _json(root / folder / "summary.json").get("provenance"), f"{folder}: no provenance"


def test_the_compensation_reach_page_is_its_stored_runs_rendered() -> None:
    root = RESULTS / "compensation_reach"
    assert (root / "README.md").read_text() == compensation_reach.readme(root), (
        "python -m wamrt.experiment.compensation_reach docs/results/compensation_reach"
    )
    for folder, t in compensation_reach.load(root).items():
        assert t["provenance"] and not t["provenance"]["dirty"], f"{folder}: a stored run from a clean tree"


def _reach_quotes() -> list[tuple[str, str]]:
    runs = compensation_reach.load(RESULTS / "compensation_reach")

    def lower(folder: str, subset: str = "moving") -> str:
        v = compensation_reach.reductions(runs[folder], subset)
        return f"{compensation_reach.percent(v[0])} / {compensation_reach.percent(v[1])} %"

    return [
        ("wide", f"64 hidden units: {lower('wide')}"),
        ("wide + ripple", f"64 hidden units and the ripple head: {lower('wide_ripple')}"),
        ("rigid", f"the paper's network: {lower('rigid_paper')}"),
        ("rigid + ripple", f"with the ripple head: {lower('rigid_ripple')} on moving samples"),
        ("rigid + ripple, all", f"{lower('rigid_ripple', 'all')} on all"),
    ]


@pytest.mark.parametrize(("what", "quoted"), _reach_quotes(), ids=[w for w, _ in _reach_quotes()])
def test_the_design_notes_quote_the_compensation_reach(what: str, quoted: str) -> None:
    design = " ".join((DOCS / "design.md").read_text().split())
    assert quoted in design, (
        f"{what}: docs/design.md does not say {quoted!r} (docs/results/compensation_reach does)"
    )


def test_the_readme_quotes_the_compensation_reach() -> None:
    runs = compensation_reach.load(RESULTS / "compensation_reach")
    rigid = compensation_reach.reductions(runs["rigid_ripple"], "moving")
    wide = compensation_reach.reductions(runs["wide_ripple"], "moving")
    for quoted in (
        f"the network with the ripple head: {compensation_reach.percent(rigid[0])} / "
        f"{compensation_reach.percent(rigid[1])} % lower on moving samples",
        f"a 64-unit network with the head gets {compensation_reach.percent(wide[1])} % on q2",
    ):
        assert quoted in README_TEXT, (
            f"the README does not say {quoted!r} (docs/results/compensation_reach does)"
        )


def _ablation_quotes() -> list[tuple[str, str]]:
    root = RESULTS / "plant_ablation"
    runs = ablation_table.load(root)
    r = ablation_table.RATIO

    def ratio(f: str) -> str:
        return ablation_table.pair(runs[f]["checks"][r]["value"])

    lo, hi = ablation_table.without_one_range(root)
    soft = runs["soft"]
    return [
        ("every effect", f"{ratio('wam')} with every effect"),
        ("without one", f"{lo[0]:.2f}-{hi[0]:.2f} / {lo[1]:.2f}-{hi[1]:.2f} without any one"),
        ("without the cable", f"{ratio('cable')} without the cable drive"),
        ("stiffer", f"4x stiffer (resonances doubled), {ratio('stiff')}"),
        ("softer", f"softer (15 / 20 Hz), {ratio('soft')}"),
        (
            "softer: ID",
            f"I_e {ablation_table.pair(soft['id']['impedance_error_rms'])} N, force-estimate error "
            f"{ablation_table.pair(soft['id']['force_estimate_rms_error'])} N",
        ),
        (
            "softer: SMC",
            f"the SMC holds ({ablation_table.pair(soft['smc']['impedance_error_rms'])} N)",
        ),
    ]


@pytest.mark.parametrize(("what", "quoted"), _ablation_quotes(), ids=[w for w, _ in _ablation_quotes()])
def test_the_readme_quotes_the_plant_ablation(what: str, quoted: str) -> None:
    assert quoted in README_TEXT, (
        f"{what}: the README does not say {quoted!r} (docs/results/plant_ablation does)"
    )


def _robustness_quotes() -> list[tuple[str, str]]:
    data = _json(RESULTS / "robustness" / "robustness.json")
    f, grid = data["findings"], data["grid"]
    (x0, x1), (z0, z1) = f["ratio_median_range"]
    keys = ("model", "link_scale", "friction_scale", "payload_kg")
    sagged = {tuple(c[k] for k in keys) for side in ("id", "smc") for c in f["diverged"][side]}
    heavy = max(grid["payload_kg"])
    per_heavy = len(grid["models"]) * len(grid["link_scale"]) * len(grid["friction_scale"])
    return [
        ("the ratio's range", f"ratio (median) is {x0:.2g}-{x1:.2g} in x and {z0:.2g}-{z1:.2g} in z"),
        ("claim", f"holds on both axes in {len(f['claim_holds'])} of {f['cells']} cells"),
        ("one axis", f"on one axis in {len(f['claim_holds_one_axis'])}"),
        ("below 2 N", f"keeps I_e below 2 N in {f['smc_below_2n_cells']} cells"),
        ("sagged cells", f"sag onto q1's stop in {len(sagged)} cells"),
        (
            "sagged with the heaviest payload",
            f"{sum(1 for c in sagged if c[3] == heavy)} of the {per_heavy} cells with a {heavy:g} kg payload",
        ),
        ("velocity faults", f"trips the velocity fault in {len(f['unstable']['smc'])} of them"),
        *_calibrated_map_quotes(data),
    ]


def _calibrated_map_quotes(off: dict[str, Any]) -> list[tuple[str, str]]:
    on = _json(RESULTS / "robustness_calibrated" / "robustness.json")
    f = on["findings"]
    rows = calibration_figures(off, on)
    (x0, x1), (z0, z1) = f["ratio_median_range"]
    heavy = rows[-1]
    at_stop = sum(r["on"]["smc_at_stop"] + r["on"]["id_at_stop"] for r in rows)
    return [
        (
            "calibrated: at a stop",
            "no cell where a joint comes to rest at its stop"
            if at_stop == 0
            else f"{at_stop} cells where a joint comes to rest at its stop",
        ),
        ("calibrated: below 2 N", f"the SMC keeps I_e below 2 N in {f['smc_below_2n_cells']} cells"),
        (
            "calibrated: ratio",
            f"ratio (median) is {x0:.2g}-{x1:.2g} in x and {z0:.2g}-{z1:.2g} in z, and the claim",
        ),
        ("calibrated: claim", f"still holds in {len(f['claim_holds'])} of {f['cells']} cells"),
        (
            "calibrated: 2 kg",
            f"from {pair(heavy['off']['smc_ie'], '.3g')} N to {pair(heavy['on']['smc_ie'], '.3g')} N",
        ),
        ("calibrated: failed", f"failed in {heavy['on']['failed']} cells"),
    ]


@pytest.mark.parametrize(("what", "quoted"), _robustness_quotes(), ids=[w for w, _ in _robustness_quotes()])
def test_the_readme_quotes_the_robustness_maps(what: str, quoted: str) -> None:
    assert quoted in README_TEXT, f"{what}: the README does not say {quoted!r} (the stored maps do)"


DESIGN = " ".join((DOCS / "design.md").read_text().split())  # its line breaks fall anywhere


def _ranged(c: dict[str, Any], members: int) -> str:
    rng = " / ".join(f"{a:.2f}-{b:.2f}" for a, b in zip(c["min"], c["max"], strict=True))
    return f"median {c['median'][0]:.2f} / {c['median'][1]:.2f} ({rng}), {c['passed']} of {members} members"


def _design_quotes() -> list[tuple[str, str]]:
    """The design notes' figures of the pairings and the map, from the stored comparisons."""
    out: list[tuple[str, str]] = []
    r = "smc_vs_id_impedance_error_ratio"
    for name, rel in (("equal", "summary.json"), ("paper", "paper/summary.json")):
        s = _json(RESULTS / rel)
        n = s["ensemble"]["members"]
        for phase in ("", "_initial", "_first_contact"):
            out.append((f"{name} pairing{phase}", _ranged(s["ensemble"]["checks"][r + phase], n)))
    fig = _json(RESULTS / "summary.json")["ensemble"]["figures"]
    paper = _json(RESULTS / "paper" / "summary.json")["ensemble"]["figures"]

    def med(f: dict[str, Any], run: str) -> str:
        m = f[run]["impedance_error_rms"]["median"]
        return f"{m[0]:.2f} / {m[1]:.2f} N"

    out += [
        ("SMC I_e", f"SMC {med(fig, 'smc')}"),
        ("ID I_e", f"ID {med(fig, 'id')} with equal models"),
        ("ID I_e, paper pairing", f"{med(paper, 'id')} in the paper pairing"),
    ]
    f = _json(RESULTS / "robustness" / "robustness.json")["findings"]
    (x0, x1), (z0, z1) = f["ratio_median_range"]
    sagged = {json.dumps(c, sort_keys=True) for side in ("id", "smc") for c in f["diverged"][side]}
    out += [
        ("map: range", f"median runs {x0:.2f}-{x1:.2f} in x and {z0:.2f}-{z1:.2f} in z"),
        ("map: cells", f"the claim holds in none of the {f['cells']} cells"),
        ("map: sagged", f"in {len(f['diverged']['id'])} cells each"),
        (
            "map: velocity faults",
            f"velocity fault in {'one' if len(f['unstable']['smc']) == 1 else 'several'}",
        ),
    ]
    assert not f["claim_holds"] and not f["claim_holds_one_axis"], "the design notes say 'none'"
    assert len(sagged) >= len(f["diverged"]["id"])
    return out


@pytest.mark.parametrize(("what", "quoted"), _design_quotes(), ids=[w for w, _ in _design_quotes()])
def test_the_design_notes_quote_the_stored_results(what: str, quoted: str) -> None:
    assert quoted in DESIGN, f"{what}: docs/design.md does not say {quoted!r} (the stored results do)"


def test_the_design_notes_quote_the_stored_fidelity_run() -> None:
    assert fidelity_table.summary_line(_json(FIDELITY)) in DESIGN
    assert fidelity_table.summary_line(_json(FIDELITY.parent / "previous" / "fidelity.json")) in DESIGN


def test_the_readme_quotes_the_stored_fig14_runs() -> None:
    """Fig. 14's paragraph: the paper surface's position run and the near-rigid surface at 500 and 100 Hz."""
    paper = _json(RESULTS / "position" / "metrics.json")
    rigid = _json(RESULTS / "fig14" / "rigid_surface" / "metrics.json")
    slow = _json(RESULTS / "fig14" / "rigid_surface_100hz" / "metrics.json")
    assert rigid["provenance"]["commit"] and slow["rate_hz"] == 100.0 and rigid["rate_hz"] == 500.0

    def clamped(m: dict[str, Any]) -> str:
        return f"{100.0 * m['clamped_cycles'] / m['cycles']:.0f} %"

    for quoted in (
        f"(peak {paper['force_peak'][0]:.0f} N at {1000.0 * paper['penetration_max_m']:.0f} mm",
        f"limit in {clamped(rigid)} of the cycles and the force peaks at {rigid['force_peak'][0]:.0f} N with "
        f"{1000.0 * rigid['penetration_max_m']:.1f} mm",
        f"at 100 Hz, {clamped(slow)} and {slow['force_peak'][0]:.0f} N",
    ):
        assert quoted in README_TEXT, f"the README does not say {quoted!r} (docs/results/fig14 does)"
    assert max(rigid["torque_peak"][0], slow["torque_peak"][0]) <= 25.0 + 1e-9  # the limit, not divergence


def test_the_readme_quotes_the_pairings_medians() -> None:
    """'its I_e is A times the inverse-dynamics controller's (...; B in the paper's pairing)'."""
    r = "smc_vs_id_impedance_error_ratio"
    eq = _json(RESULTS / "summary.json")["ensemble"]["checks"][r]["median"]
    pp = _json(RESULTS / "paper" / "summary.json")["ensemble"]["checks"][r]["median"]
    quoted = (
        f"I_e is {eq[0]:.2f} / {eq[1]:.2f} times the inverse-dynamics controller's (ensemble medians; "
        f"{pp[0]:.2f} / {pp[1]:.2f} in the paper's pairing)"
    )
    assert quoted in README_TEXT, quoted


def test_the_design_notes_quote_the_stored_calibration_runs() -> None:
    """The gravity calibration's table: each tool mass's stored ``wamrt calibrate --lockstep --check``."""
    design = (DOCS / "design.md").read_text()
    residuals: list[float] = []
    for kg in (0, 1, 2):
        d = _json(RESULTS / "calibration" / f"calibrate_{kg}kg.json")
        assert d["provenance"]["commit"] and f"--payload-kg {kg}" in d["provenance"]["command"]
        b, a = d["check"]["before"]["rms_n"], d["check"]["after"]["rms_n"]
        row = f"| {kg} kg | {b[0]:.2f}, {b[1]:.2f} N | {a[0]:.2f}, {a[1]:.2f} N |"
        assert row in design, row
        residuals += d["calibration"]["residual_rms"]
    assert f"{min(residuals):.2f}-{max(residuals):.2f} N m RMS" in DESIGN


def test_which_effect_leaves_what_is_the_ablations_identification() -> None:
    """The held-out residual (moving samples) of each plant's own identified set, as the design notes and
    the README quote it, and the ripple head's q2 residual beside the ripple-free plant's."""

    def moving(folder: str) -> list[float]:
        d = _json(RESULTS / "plant_ablation" / folder / "identified.json")
        v: list[float] = d["held_out_rms_torque_residual"]["moving"]["identified"]
        return v

    wam, load, ripple, cable = moving("wam"), moving("load_friction"), moving("cogging_nm"), moving("cable")
    head = _json(ROOT / "wamrt" / "compensator" / "data" / "compensator_ripple.json")
    head_q2 = head["training"]["held_out_rms_torque_residual"]["moving"]["identified_plus_network"][1]
    for quoted in (
        f"({wam[0]:.3f} -> {load[0]:.3f} N m without it)",
        f"the ripple ({wam[1]:.3f} -> {ripple[1]:.3f}) and the cable's dynamics (-> {cable[1]:.3f})",
        f"takes q2 to {head_q2:.3f} N m, near the {ripple[1]:.3f}",
    ):
        assert quoted in DESIGN, quoted
    assert (
        f"({wam[1]:.3f} -> {head_q2:.3f} N m, against {ripple[1]:.3f} with the ripple turned off"
        in README_TEXT
    )


def _paragraph(text: str, start: str, end: str = "\n\n") -> str:
    i = text.index(start)
    return text[i : text.index(end, i + len(start))]


def _decimals(text: str) -> list[str]:
    import re

    return re.findall(r"(?<![\w.])\d+\.\d+(?![\w.])", text)


@pytest.mark.parametrize(
    ("page", "start", "end"),
    [
        ("README.md", "The paper's laws are all runnable", "\n\n"),
        ("docs/design.md", "- The SMC's Eq. (29) terms", "\n- "),
    ],
    ids=["README: the laws' paragraph", "design: Eq. (29)"],
)
def test_the_laws_prose_quotes_the_laws_table(page: str, start: str, end: str) -> None:
    """Every decimal figure in the prose about the laws is one of the laws table's, as printed or rounded
    to the prose's digits: the prose cannot drift from the stored variants."""
    from wamrt.experiment.laws_table import load_rows

    table = " ".join(load_rows(RESULTS))
    values = [float(x) for x in _decimals(table)]
    prose = _paragraph((ROOT / page).read_text(), start, end)
    figures = _decimals(prose)
    assert len(figures) >= 6, "the paragraph moved: no figures found"
    for fig in figures:
        digits = len(fig.split(".")[1])
        assert any(round(v, digits) == float(fig) for v in values), f"{page}: {fig} is not in the laws table"


def test_the_readme_prose_quotes_the_default_ensemble() -> None:
    """Figures the Results prose repeats from the default and ideal-plant ensembles."""
    d = _json(RESULTS / "summary.json")["ensemble"]
    ideal = _json(DOCS / "results_ideal_plant" / "summary.json")["ensemble"]
    v = "velocity_error_vs_fd_ratio"

    def p2(x: list[float]) -> str:
        return f"{x[0]:.2f} / {x[1]:.2f}"

    fig = d["figures"]
    for quoted in (
        f"(error ratio {p2(d['checks'][v]['median'])}, ensemble median), where on the ideal plant it was "
        f"worse ({p2(ideal['checks'][v]['median'])})",
        f"(the paper's network: {p2(fig['smc']['impedance_error_rms']['median'])} N)",
        f"({p2(fig['id']['impedance_error_rms']['median'])} N) and the force-estimate error",
        f"N ({p2(fig['smc']['force_estimate_rms_error']['median'])} N). So the daemon's default",
    ):
        assert quoted in README_TEXT, quoted


def _has_provenance(d: Any) -> bool:
    if not isinstance(d, dict):
        return False
    prov = d.get("provenance") or d.get("training", {}).get("provenance")
    return isinstance(prov, dict) and all(prov.get(k) for k in ("commit", "date", "command", "machine"))


def test_every_stored_result_names_where_it_came_from() -> None:
    """Each results JSON carries its commit, date, command and machine, or sits under a folder whose own
    result does (a comparison's per-run metrics under its summary, a calibration file beside its run)."""
    missing = []
    for p in sorted([*DOCS.rglob("*.json"), *(ROOT / "wamrt" / "compensator" / "data").glob("*.json")]):
        if p.name.endswith(".events.json") or _has_provenance(_json(p)):
            continue
        covered = False
        for folder in p.parents:
            if folder in (DOCS.parent, ROOT / "wamrt"):
                break
            if any(q != p and _has_provenance(_json(q)) for q in folder.glob("*.json")):
                covered = True
                break
        if not covered:
            missing.append(str(p.relative_to(ROOT)))
    # The ideal plant's shipped set and network predate provenance (docs/results_ideal_plant.md says so).
    assert missing == [], missing


def test_the_design_notes_quote_the_free_space_floor_by_phase() -> None:
    def ph(run: str, phase: str) -> str:
        v = _json(RESULTS / "calibration" / f"calibrate_{run}.json")["check"]["before"]["rms_by_phase_n"][
            phase
        ]
        return f"{v[0]:.2f}, {v[1]:.2f} N"

    for quoted in (
        f"the approach shows {ph('0kg', 'approach')} and the return {ph('0kg', 'return')}",
        f"the paper's motion, where it expects contact, {ph('0kg', 'paper')}",
        f"phases show {ph('ideal_plant_0kg', 'approach')}, {ph('ideal_plant_0kg', 'return')} and "
        f"{ph('ideal_plant_0kg', 'paper')}",
    ):
        assert quoted in DESIGN, quoted


@pytest.mark.parametrize(
    "variant", ["observer_paper_law", "paper_as_printed", "smc_eq29", "paper_as_printed_eq29"]
)
def test_each_laws_variants_page_is_its_stored_results_rendered(variant: str) -> None:
    page = RESULTS / "laws" / f"{variant}.md"
    assert page.read_text() == results_page(RESULTS / "laws" / variant / "summary.json", page)


def test_the_renderers_refuse_a_missing_result_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    missing = tmp_path / "nothing"
    missing.mkdir()
    assert headline_table.main([str(missing), str(missing)]) == 2
    assert fidelity_table.main([str(missing / "fidelity.json")]) == 2
    assert ablation_table.main([str(missing)]) == 2
    assert compensation_reach.main([str(missing)]) == 2
    err = capsys.readouterr().err
    assert "headline_table: cannot render" in err and "fidelity_table: cannot render" in err
    assert "ablation_table: cannot render" in err and "compensation_reach: cannot render" in err
    assert list(missing.iterdir()) == []  # no README written


def test_the_readme_quotes_the_stored_reply_benches() -> None:
    from wamrt.bench.replies import stored_sets, summary

    sets = stored_sets(RESULTS / "bench" / "replies")
    assert sets, "no stored run of wamrt bench --target replies"
    for name, runs in sets:
        assert len(runs) == 3, f"set {name}: 500 Hz, 500 Hz with the dashboard and 1 kHz with it"
        for r in runs:
            assert not r["provenance"]["dirty"], f"set {name}: a stored run from a clean tree"
            assert summary(r) in README_TEXT, (
                f"the README does not say {summary(r)!r} "
                "(python -m wamrt.bench.replies docs/results/bench/replies)"
            )
