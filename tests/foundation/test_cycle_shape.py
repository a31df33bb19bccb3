"""The daemon's cycle stays small and typed, as written down here: a newcomer finds where a mode changes,
where the torque is decided and where it is limited, each in one place."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
RT = ROOT / "wamrt" / "rt"
CYCLE_MODULES = ("cycle", "supervisor", "sequencer", "manager", "estimator", "recorder", "daemon", "commands")
MODE_NAMES = {"disconnected", "idle", "active", "fault"}


def _targets(node: ast.AST) -> list[ast.expr]:
    if isinstance(node, ast.Assign):
        return list(node.targets)
    if isinstance(node, ast.AnnAssign):
        return [node.target]
    return []


def _is_self(node: ast.expr) -> bool:
    return isinstance(node, ast.Name) and node.id == "self"


def _tree(name: str) -> ast.Module:
    return ast.parse((RT / f"{name}.py").read_text())


def test_the_daemon_module_is_at_most_300_lines_and_no_function_in_the_loop_over_60() -> None:
    assert len((RT / "daemon.py").read_text().splitlines()) <= 300
    long = []
    for name in CYCLE_MODULES:
        for node in ast.walk(_tree(name)):
            if isinstance(node, ast.FunctionDef) and node.end_lineno is not None:
                n = node.end_lineno - node.lineno + 1
                if n > 60:
                    long.append(f"{name}.{node.name}: {n} lines")
    assert not long, long


def test_the_cycle_probes_no_capability_by_name() -> None:
    """Observer and controller capabilities are protocol members (``Observer.stuck``, ``free_motion``,
    ``cached_terms``; ``Controller.s``), not ``getattr`` / ``hasattr`` probes."""
    hits = []
    for name in CYCLE_MODULES:
        for node in ast.walk(_tree(name)):
            if (
                isinstance(node, ast.Call)
                and isinstance(node.func, ast.Name)
                and node.func.id in ("getattr", "hasattr")
            ):
                hits.append(f"{name}.py:{node.lineno}: {node.func.id}")
    assert not hits, hits


def test_the_mode_changes_in_one_place_and_is_never_a_string_in_the_loop() -> None:
    writes = []
    strings = []
    for name in CYCLE_MODULES:
        tree = _tree(name)
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                for sub in ast.walk(node):
                    targets = _targets(sub)
                    for t in targets:
                        if isinstance(t, ast.Attribute) and t.attr == "mode" and _is_self(t.value):
                            writes.append(f"{name}.{node.name}")
            if isinstance(node, ast.Compare):
                for c in [node.left, *node.comparators]:
                    if isinstance(c, ast.Constant) and c.value in MODE_NAMES:
                        strings.append(f"{name}.py:{node.lineno}: {c.value!r}")
    assert sorted(set(writes)) == ["supervisor.__init__", "supervisor._enter"], writes
    assert not strings, strings


def test_the_torque_is_limited_in_one_place() -> None:
    """Every torque the manager hands out passes ``ControllerManager.emit`` (the supervisor's
    ``TorqueLimit``): the only writes of the manager's ``tau`` outside a start are there."""
    tree = _tree("manager")
    writers = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef):
            for sub in ast.walk(node):
                for t in _targets(sub):
                    if isinstance(t, ast.Attribute) and t.attr == "tau":
                        writers.add(node.name)
    assert writers == {"__init__", "emit", "start"}, writers
    clamps = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr == "clamp"]
    assert len(clamps) == 1
