"""The paper's Figs. 4-5 (``wamrt train --plots``): both figures written, and the results page shows them
only when they exist."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from wamrt.experiment.compensation_plots import FIGURES, plot_compensation
from wamrt.experiment.results_doc import write_results_doc


def test_both_figures_are_written_and_the_results_page_links_them(tmp_path: Path) -> None:
    t = np.arange(0.0, 20.0, 0.002)
    measured = np.stack([np.sin(t), 0.5 * np.cos(t)], axis=1)
    names = plot_compensation(
        tmp_path, t, measured, {"identified": measured * 0.9, "datasheet": 0 * measured}
    )
    assert names == list(FIGURES)
    for n in names:
        assert (tmp_path / n).stat().st_size > 10_000  # a real PNG with axes and traces
    # a comparison's summary as wamrt experiment --compare writes it (the shipped results page's)
    summary = json.loads((Path(__file__).parents[2] / "docs" / "results" / "summary.json").read_text())
    assert "compensation" in summary
    (tmp_path / "summary.json").write_text(json.dumps(summary))
    page = write_results_doc(tmp_path / "summary.json", tmp_path.parent / "page.md").read_text()
    for n in names:
        assert f"{tmp_path.name}/{n}" in page
    (tmp_path / FIGURES[0]).unlink()
    page = write_results_doc(tmp_path / "summary.json", tmp_path.parent / "page.md").read_text()
    assert FIGURES[0] not in page and FIGURES[1] in page
