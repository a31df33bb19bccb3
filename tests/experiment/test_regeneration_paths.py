"""``wamrt identify`` and ``wamrt train`` write a new file under the current directory unless told
otherwise, and the package's shipped identified set and network only with ``--install``."""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any

import pytest

from wamrt.cli import main
from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
from wamrt.experiment import identify as workflows

SHIPPED = (DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH)


def _digests() -> list[str]:
    return [hashlib.sha256(p.read_bytes()).hexdigest() for p in SHIPPED]


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> list[dict[str, Any]]:
    """The workflows replaced by recorders that write their output (never a shipped file) like the real
    ones; the current directory a fresh one."""
    seen: list[dict[str, Any]] = []

    def fake(kind: str):
        def run(**kw: Any) -> dict[str, Any]:
            seen.append({"kind": kind, **kw})
            out = Path(kw["out_path"])
            if out.resolve() not in {p.resolve() for p in SHIPPED}:
                out.write_text("{}\n")
            return {"kind": kind}

        return run

    monkeypatch.setattr(workflows, "identify", fake("identify"))
    monkeypatch.setattr(workflows, "train", fake("train"))
    monkeypatch.chdir(tmp_path)
    return seen


@pytest.mark.parametrize(
    ("command", "default"),
    [("identify", "out/identify/identified.json"), ("train", "out/train/network.json")],
)
def test_by_default_a_new_file_under_the_current_directory(
    calls, tmp_path: Path, capsys, command: str, default: str
) -> None:
    before = _digests()
    assert main([command]) == 0
    (call,) = calls
    assert Path(call["out_path"]) == Path(default) and (tmp_path / default).exists()
    out = capsys.readouterr().out
    assert default in out and "the shipped one is unchanged" in out
    assert _digests() == before


@pytest.mark.parametrize(
    ("command", "shipped"), [("identify", DEFAULT_IDENTIFIED_PATH), ("train", DEFAULT_NETWORK_PATH)]
)
def test_the_shipped_file_only_with_install(calls, capsys, command: str, shipped: Path) -> None:
    assert main([command, "--out", str(shipped)]) == 2
    assert "--install" in capsys.readouterr().err and calls == []
    assert main([command, "--install", "--out", "x.json"]) == 2
    assert calls == []
    assert main([command, "--install"]) == 0
    (call,) = calls
    assert Path(call["out_path"]) == shipped and "installed" in capsys.readouterr().out


def test_an_explicit_out_is_written_with_its_folders(calls, tmp_path: Path) -> None:
    assert main(["train", "--out", "a/b/net.json", "--json"]) == 0
    assert (tmp_path / "a" / "b" / "net.json").exists()


def test_train_without_torch_names_the_extra_before_running(
    calls, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    monkeypatch.setitem(sys.modules, "torch", None)  # import torch now fails as when it is not installed
    assert main(["train"]) == 2
    assert "pip install 'wamrt[train]'" in capsys.readouterr().err and calls == []
