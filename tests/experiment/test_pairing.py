"""The two pairings of the SMC vs inverse-dynamics comparison: which model each controller is given, the
Eq. (1) nominal model the paper pairing's ID run uses, and the results page showing both."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, NOMINAL_KINDS, resolve_params
from wamrt.config import Scenario
from wamrt.experiment.compare import (
    PAPER_ID_NOMINAL,
    PAPER_RUNS,
    RUNS,
    figures_summary,
    member_figures,
    run_member,
    run_models,
)
from wamrt.experiment.results_robustness import pairing_section
from wamrt.experiment.runner import resolve_nominal


def test_paper_pairing_gives_id_the_eq1_model_and_no_network():
    assert run_models("paper", "id", "identified", "default") == ("identified_coulomb", None)
    assert PAPER_ID_NOMINAL == "identified_coulomb"
    for name in ("smc", "position"):
        assert run_models("paper", name, "identified", "default") == ("identified", "default")
    for name in ("smc", "id", "position"):
        assert run_models("equal", name, "identified", "default") == ("identified", "default")
    with pytest.raises(ValueError, match="unknown pairing 'ideal'"):
        run_models("ideal", "id", "identified", "default")
    assert [r[0] for r in PAPER_RUNS] == ["smc", "id"] and PAPER_RUNS == RUNS[:2]


def test_another_plants_identified_set_pairs_id_with_its_own_eq1_fit():
    """The ideal plant's comparison names its own identified set: the paper pairing's ID run gets that set's
    Coulomb + viscous fit, not the shipped (WAM-like) one's."""
    ideal = "wamrt/compensator/data/ideal_plant/identified_params.json"
    nominal, comp = run_models("paper", "id", ideal, "x/compensator.json")
    assert (nominal, comp) == (ideal + "#coulomb", None)
    got = resolve_params(str(Path(__file__).resolve().parents[2] / nominal))
    stored = json.loads((Path(__file__).resolve().parents[2] / ideal).read_text())["coulomb"]
    assert got.to_dict() == stored["params"] != resolve_params("identified_coulomb").to_dict()
    assert run_models("paper", "smc", ideal, "x/compensator.json") == (ideal, "x/compensator.json")


def test_the_eq1_model_is_the_stored_coulomb_viscous_fit():
    assert "identified_coulomb" in NOMINAL_KINDS
    p = resolve_params("identified_coulomb")
    stored = json.loads(DEFAULT_IDENTIFIED_PATH.read_text())["coulomb"]
    assert p.to_dict() == stored["params"]
    # Coulomb + viscous only (Eq. (1)): no Stribeck term, unlike the shipped identified set.
    assert p.stribeck[0] == (0.0, 0.0)
    assert resolve_params("identified").stribeck[0] != (0.0, 0.0)
    assert (p.fc1, p.fv1) == (stored["base"]["fc1"], stored["base"]["fv1"])
    model, label = resolve_nominal("identified_coulomb")
    assert label == "identified_coulomb" and model.params.name == "identified_coulomb"


def test_a_paper_member_runs_id_on_eq1_without_network_and_smc_with_it():
    runs = run_member(
        Scenario(),
        0,
        runs=PAPER_RUNS,
        duration=0.02,
        observer="truth",
        pairing="paper",
        shadow_observers=(),
    )
    assert (runs["id"]["nominal_model"], runs["id"]["compensator"]) == ("identified_coulomb", "none")
    assert runs["smc"]["nominal_model"] == "identified"
    assert runs["smc"]["compensator"] == "compensator.json"
    equal = run_member(Scenario(), 0, runs=PAPER_RUNS, duration=0.02, observer="truth", shadow_observers=())
    assert (equal["id"]["nominal_model"], equal["id"]["compensator"]) == ("identified", "compensator.json")


def test_figures_summary_gives_each_runs_spread_without_nans():
    members = [
        {"smc": {"impedance_error_rms": [1.0, 2.0]}},
        {"smc": {"impedance_error_rms": [3.0, float("nan")]}},
        {"smc": {"impedance_error_rms": [2.0, 4.0]}},
    ]
    s = figures_summary(members)["smc"]["impedance_error_rms"]
    assert s == {"median": [2.0, 3.0], "min": [1.0, 2.0], "max": [3.0, 4.0]}
    assert member_figures(
        {"smc": {"controller": "smc", "impedance_error_rms": [1.0, 2.0]}, "pairing": "x"}
    ) == {"smc": {"impedance_error_rms": [1.0, 2.0]}}


def _summary(pairing, id_model, ratio):
    figs = {
        f: {"median": [1.0, 2.0], "min": [0.5, 1.5], "max": [1.5, 2.5]}
        for f in ("impedance_error_rms", "impedance_error_rms_initial", "impedance_error_rms_first_contact")
    }
    checks = {
        c: {"value": ratio, "limit": 0.5, "ok": False}
        for c in (
            "smc_vs_id_impedance_error_ratio",
            "smc_vs_id_impedance_error_ratio_initial",
            "smc_vs_id_impedance_error_ratio_first_contact",
        )
    }
    return {
        "pairing": pairing,
        "smc": {"controller": "smc", "nominal_model": "identified", "compensator": "compensator.json"},
        "id": {"controller": "id", "nominal_model": id_model, "compensator": "none"},
        "checks": checks,
        "ensemble": {
            "members": 16,
            "checks": {
                k: {"median": ratio, "min": [0.1, 0.2], "max": [0.9, 1.0], "passed": 3} for k in checks
            },
            "figures": {"smc": figs, "id": figs},
        },
    }


def test_the_results_page_reports_both_pairings_with_their_spread():
    page = "\n".join(
        pairing_section(
            _summary("equal", "identified", [0.8, 0.9]),
            _summary("paper", "identified_coulomb", [0.6, 0.7]),
            "results/paper",
        )
    )
    assert "| equal | identified / compensator.json | identified / none | 0.8 / 0.9; 0.8 (0.1-0.9)" in page
    assert (
        "| paper | identified / compensator.json | identified_coulomb / none | 0.6 / 0.7; 0.6 (0.1-0.9)"
        in page
    )
    assert "3 of 16" in page
    assert "| paper | t < 2 s (approach) | 1 (0.5-1.5) / 2 (1.5-2.5) |" in page
    assert "| equal | first 0.5 s of contact |" in page
    only_equal = "\n".join(
        pairing_section(_summary("equal", "identified", [0.8, 0.9]), None, "results/paper")
    )
    assert "has not been run" in only_equal


@pytest.mark.slow
def test_the_cli_writes_the_paper_pairing_beside_the_equal_one(tmp_path, capsys):
    from wamrt.cli import main

    out = tmp_path / "results"
    base = ["experiment", "--compare", "--duration", "0.1", "--observer", "truth", "--out", str(out)]
    assert main([*base, "--pairing", "paper"]) == 0
    paper = json.loads((out / "paper" / "summary.json").read_text())
    assert paper["pairing"] == "paper" and set(paper) >= {"smc", "id"} and "position" not in paper
    assert paper["id"]["nominal_model"] == "identified_coulomb"
    assert "needs the equal pairing" in capsys.readouterr().out
    assert main(base) == 0  # the equal pairing: the page shows both
    page = (tmp_path / "results.md").read_text()
    assert "| paper | identified / compensator.json | identified_coulomb / none |" in page
    assert "| equal | identified / compensator.json | identified / compensator.json |" in page
