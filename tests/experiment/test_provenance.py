"""Every stored comparison says where it came from: commit, date, command, machine."""

from __future__ import annotations

import datetime
import json
import subprocess
from pathlib import Path

from wamrt.config import Scenario
from wamrt.experiment.compare import RUNS, compare
from wamrt.experiment.provenance import provenance


def test_provenance_names_the_commit_date_command_and_machine() -> None:
    p = provenance()
    root = Path(__file__).parents[2]
    head = subprocess.run(("git", "rev-parse", "HEAD"), cwd=root, capture_output=True, text=True)
    if head.returncode == 0:
        assert p["commit"] == head.stdout.strip() and len(p["commit"]) == 40
    age = datetime.datetime.now(datetime.UTC) - datetime.datetime.fromisoformat(p["date"])
    assert abs(age.total_seconds()) < 60
    assert p["command"] and p["machine"]["cpus"] >= 1 and p["machine"]["python"].startswith("3.")


def test_a_comparison_summary_carries_its_provenance(tmp_path: Path) -> None:
    compare(Scenario(), tmp_path, duration=0.2, observer="truth", compensator=None, runs=RUNS[:1])
    disk = json.loads((tmp_path / "summary.json").read_text())
    assert disk["provenance"]["date"] and "machine" in disk["provenance"]
