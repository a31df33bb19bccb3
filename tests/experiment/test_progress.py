"""Progress of the long commands: a bar with an ETA on a terminal's stderr, plain lines elsewhere or with
``--json`` (stdout stays parseable), nothing when off. (That an ensemble reports every member:
``test_compare``; that the map's output does not depend on it: ``test_robustness``.)"""

from __future__ import annotations

import io
import json
import re
from typing import Any

from wamrt.cli import main
from wamrt.experiment.progress import LINE_STEPS, Progress


class Terminal(io.StringIO):
    """A stream that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def test_off_a_terminal_a_line_each_tenth_with_the_eta_and_nothing_on_stdout(capsys: Any) -> None:
    log = io.StringIO()
    with Progress(40, "robustness map", "members", stream=log) as p:
        assert p.mode == "lines"
        for k in range(1, 41):
            p(k, 40)
    lines = log.getvalue().splitlines()
    assert len(lines) == LINE_STEPS
    assert lines[0].startswith("robustness map: 4/40 members (10 %)")
    assert all("ETA" in line for line in lines[:-1])
    assert lines[-1].startswith("robustness map: 40/40 members (100 %)") and "ETA" not in lines[-1]
    assert capsys.readouterr().out == ""


def test_on_a_terminal_a_bar_with_the_rate_and_eta() -> None:
    tty = Terminal()
    with Progress(5, "lock-step", "runs", stream=tty) as p:
        assert p.mode == "bar"
        for k in range(1, 6):
            p.update(k, postfix="loss 0.0100")
    out = tty.getvalue()
    assert "lock-step" in out and "5/5" in out and "loss 0.0100" in out
    assert re.search(r"\[\d+:\d\d<\d+:\d\d", out)  # elapsed < remaining


def test_json_output_or_off_means_no_bar_even_on_a_terminal() -> None:
    tty = Terminal()
    p = Progress(10, "lock-step", "runs", stream=tty, json_output=True)
    assert p.mode == "lines"
    p.update(10)
    assert "|" not in tty.getvalue() and "10/10 runs" in tty.getvalue()  # a line, no bar
    quiet = Terminal()
    off = Progress(10, "x", stream=quiet, enabled=False)
    off.update(5)
    off.close()
    assert off.mode == "off" and quiet.getvalue() == ""


def test_a_run_that_knows_another_total_replaces_it() -> None:
    log = io.StringIO()
    p = Progress(100, "map", "members", stream=log)
    p(2, 4)
    p(4, 4)
    assert p.total == 4
    assert log.getvalue().splitlines()[-1].startswith("map: 4/4 members (100 %)")


def test_fidelity_json_keeps_stdout_parseable_and_has_no_bar(monkeypatch: Any, capsys: Any) -> None:
    import wamrt.experiment.fidelity as fidelity

    seen: dict[str, Any] = {}

    def fake_run(cfg: Any, scenario: Any, duration_s: float, **kw: Any) -> dict[str, Any]:
        ensemble, bar = kw["ensemble"], kw["bar"]
        shown = bar(ensemble, "lock-step", "runs")
        seen["mode"] = shown.mode
        shown.update(ensemble)
        shown.close()
        return {"duration_s": duration_s, "lockstep_members": ensemble}

    monkeypatch.setattr(fidelity, "run_fidelity", fake_run)
    monkeypatch.setattr("sys.stderr", Terminal())
    assert main(["fidelity", "--json", "--duration", "2", "--ensemble", "3"]) == 0
    assert json.loads(capsys.readouterr().out) == {"duration_s": 2.0, "lockstep_members": 3}
    assert seen["mode"] == "lines"
