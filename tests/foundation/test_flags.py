"""One meaning per option across the commands, and the README's command lines equal to the parsers: every
option it shows exists on that command, every choice it lists is one, and every default it shows in
square brackets is argparse's."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from wamrt.cli import build_parser
from wamrt.cli_args import Renamed
from wamrt.config import BUS_INTERFACES

ROOT = Path(__file__).resolve().parents[2]
METAVAR = re.compile(r"[A-Z][A-Z0-9_]*(\.\w+)?")
"""A placeholder in the README (F, N, HZ, F.log, PATH), not a value."""


def commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def options(command: argparse.ArgumentParser) -> dict[str, argparse.Action]:
    """Option string -> action, without the renamed (refused) ones."""
    return {o: a for a in command._actions for o in a.option_strings if not isinstance(a, Renamed)}


COMMANDS = commands()
WITH_CONFIG = {"config", "token", "daemon", "emulator", "dashboard", "demo", "fidelity", "bench", "record"}
WITH_JSON = {
    "config",
    "experiment",
    "fidelity",
    "identify",
    "train",
    "bench",
    "telemetry-bench",
    "dashboard-bench",
}


def test_the_commands_listed_here_exist() -> None:
    assert set(COMMANDS) >= WITH_CONFIG | WITH_JSON


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_each_option_means_one_thing_on_every_command(name: str) -> None:
    opts = options(COMMANDS[name])
    assert "--log-level" in opts and opts["--log-level"].choices == ("debug", "info", "warning", "error")
    assert "--interface" not in opts, "the CAN interface is --bus"
    if "--bus" in opts:
        assert set(opts["--bus"].choices) <= set(BUS_INTERFACES) and opts["--bus"].default is None
        assert {"--channel", "--bus-port", "--multicast-scope"} <= set(opts)
    if "--port" in opts:
        assert name in ("dashboard", "demo") and "HTTP" in (opts["--port"].help or ""), name
    assert name not in WITH_CONFIG or "--config" in opts, name
    assert name not in WITH_JSON or "--json" in opts, name


def test_the_demo_does_not_offer_the_in_process_bus() -> None:
    assert "virtual" not in options(COMMANDS["demo"])["--bus"].choices
    assert "virtual" in options(COMMANDS["daemon"])["--bus"].choices


def readme_command_lines() -> list[tuple[str, str]]:
    """(command, its options text) for each ``wamrt COMMAND ...`` of the README's Commands block."""
    text = (ROOT / "README.md").read_text()
    block = text.split("## Commands\n", 1)[1].split("\n## ", 1)[0]
    out = []
    for line in block.splitlines():
        if not line.startswith("    "):
            continue
        code = line.split("#", 1)[0]
        for m in re.finditer(r"\bwamrt ([a-z][\w-]*)(.*?)(?=\bwamrt |$)", code):
            out.append((m.group(1), m.group(2).replace(" / ", " ").strip()))
    return out


def shown_options(text: str) -> list[tuple[str, str | None, bool]]:
    """(option, value or None, in brackets) in a README command line."""
    found = []
    tokens = re.findall(r"\[[^\]]*\]|\S+", text)
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        if tok.startswith("["):
            opt, _, value = tok[1:-1].partition(" ")
            found.append((opt, value or None, True))
        elif tok.startswith("--"):
            nxt = tokens[i + 1] if i + 1 < len(tokens) else ""
            takes = nxt and not nxt.startswith(("--", "["))
            found.append((tok, nxt if takes else None, False))
            i += 1 if takes else 0
        i += 1
    return found


LINES = readme_command_lines()


def test_the_readme_block_is_found() -> None:
    shown = {c for c, _ in LINES}
    assert {"demo", "daemon", "emulator", "experiment", "identify", "train", "bench", "config"} <= shown


@pytest.mark.parametrize(("name", "text"), LINES, ids=[f"{c} {t}"[:60] for c, t in LINES])
def test_the_readme_shows_the_real_options_and_defaults(name: str, text: str) -> None:
    assert name in COMMANDS, f"the README shows `wamrt {name}`, which is no command"
    opts = options(COMMANDS[name])
    for opt, value, bracketed in shown_options(text):
        assert opt in opts, f"`wamrt {name}` has no {opt}"
        action = opts[opt]
        if value is None:
            assert not bracketed or action.nargs == 0, f"{opt} of `wamrt {name}` takes a value"
            continue
        if METAVAR.fullmatch(value):
            continue
        alternatives = [v for v in value.split("|") if not METAVAR.fullmatch(v)]
        if len(value.split("|")) > 1:
            if action.choices is not None:
                assert set(alternatives) <= set(action.choices), (name, opt, value, action.choices)
            continue
        if bracketed:
            convert = action.type if callable(action.type) else str
            assert convert(value) == action.default, (
                f"`wamrt {name} {opt}`: README {value}, code {action.default}"
            )
        elif action.choices is not None:
            assert value in action.choices, (name, opt, value)
