"""The guard on the published figures (``wamrt.experiment.science_guard``): the default comparison's
headline figures lie in the bands of the committed ensemble, and degrading one part of the pipeline (the
observer's gains, the compensator, the SMC's gain) moves at least one out: the guard fires."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from wamrt.config import Scenario
from wamrt.experiment.compare import compare
from wamrt.experiment.science_guard import bands, headline, violations

SUMMARY = Path(__file__).parents[2] / "docs" / "results" / "summary.json"


@pytest.fixture(scope="module")
def band() -> dict[str, list[tuple[float, float]]]:
    return bands(json.loads(SUMMARY.read_text()))


def _run(tmp_path: Path, scenario: Scenario, **kw: Any) -> dict[str, list[float]]:
    return headline(compare(scenario, tmp_path, **kw))


@pytest.mark.slow
def test_the_default_comparison_is_inside_the_committed_bands(tmp_path: Path, band) -> None:
    bad = violations(_run(tmp_path, Scenario()), band)
    assert not bad, "the published figures moved (regenerate docs/results if intended):\n" + "\n".join(bad)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("label", "scenario", "kw"),
    [
        ("observer gains / 4", Scenario(observer={"hosm": {"L": [12.5, 125.0]}}), {}),
        ("no compensator", Scenario(), {"compensator": None}),
        ("SMC gain K_g / 5", Scenario(controller={"smc": {"K_g": [2.0, 2.0]}}), {}),
    ],
)
def test_a_degraded_part_fires_the_guard(tmp_path: Path, band, label: str, scenario: Scenario, kw) -> None:
    bad = violations(_run(tmp_path, scenario, **kw), band)
    assert bad, f"{label}: every headline figure stayed in its band"


def test_bands_need_an_ensemble() -> None:
    summary = json.loads(SUMMARY.read_text())
    summary.pop("ensemble")
    with pytest.raises(ValueError, match="ensemble"):
        bands(summary)
