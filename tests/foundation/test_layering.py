"""The product's imports run downhill: every import (module level or inside a function) goes to a lower
layer, so there are no circles between the packages; no product module reaches into another object's
private attributes (python-can's among them)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("wamrt", "sim_backend", "dashboard")

LAYERS: tuple[tuple[str, ...], ...] = (
    ("wamrt.native",),
    (
        "wamrt",
        "wamrt.values",
        "wamrt.stats",
        "wamrt.settings",
        "wamrt.impedance_rules",
        "wamrt.stall_monitor",
        "wamrt.ports",
    ),
    ("wamrt.trajectory_settings",),
    ("wamrt.config",),
    ("wamrt.cli_args",),
    ("wamrt.model", "wamrt.protocol"),
    ("wamrt.trajectory",),
    ("wamrt.estimation", "wamrt.control"),
    ("wamrt.compensator", "wamrt.gravity"),
    ("wamrt.validate", "wamrt.wire"),
    ("wamrt.rt",),
    ("wamrt.api",),
    ("sim_backend",),
    ("dashboard",),
    ("wamrt.experiment",),
    ("wamrt.calibration",),
    ("wamrt.bench",),
    ("wamrt.cli", "wamrt.native_build"),
    ("wamrt.__main__",),
)
"""Bottom first; docs/design.md ("Layers") says what each holds."""

LAYER_OF = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}

NAMEDTUPLE_API = {"_fields", "_replace", "_asdict", "_make", "_field_defaults"}
"""Underscore names that are NamedTuple's public API."""


def _unit(module: str) -> str:
    parts = module.split(".")
    return ".".join(parts[:2]) if parts[0] == "wamrt" and len(parts) > 1 else parts[0]


def _modules() -> list[tuple[str, Path]]:
    out = []
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            mod = ".".join(f.relative_to(ROOT).with_suffix("").parts)
            out.append((mod.removesuffix(".__init__"), f))
    return out


def _imports(tree: ast.AST) -> list[tuple[str, int]]:
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.append((node.module, node.lineno))
    return [(m, n) for m, n in found if m.split(".")[0] in PACKAGES]


def test_every_unit_has_a_layer() -> None:
    units = {_unit(mod) for mod, _ in _modules()}
    assert units <= set(LAYER_OF), f"units without a layer: {sorted(units - set(LAYER_OF))}"


def test_imports_run_downhill() -> None:
    uphill = []
    for mod, path in _modules():
        src = _unit(mod)
        for target, line in _imports(ast.parse(path.read_text())):
            dst = _unit(target)
            if dst != src and LAYER_OF[dst] >= LAYER_OF[src]:
                uphill.append(f"{path.relative_to(ROOT)}:{line}: {src} imports {target}")
    assert not uphill, "\n".join(uphill)


def test_the_check_sees_an_uphill_import() -> None:
    """The rule itself: control importing the daemon, or the configuration importing the model or a
    factory, fails."""
    tree = ast.parse("def f():\n    from wamrt.rt.daemon import ControlDaemon\n")
    ((target, _),) = _imports(tree)
    assert LAYER_OF[_unit(target)] > LAYER_OF["wamrt.control"]
    for above in ("wamrt.model", "wamrt.trajectory", "wamrt.control", "wamrt.estimation", "wamrt.rt"):
        assert LAYER_OF[above] > LAYER_OF["wamrt.config"]


def test_the_configuration_imports_only_the_settings_layer() -> None:
    """``wamrt.config`` sits below everything that reads it: it imports the settings library, the impedance
    rules and the trajectory's settings type, nothing else of the project's."""
    path = ROOT / "wamrt" / "config.py"
    targets = {t for t, _ in _imports(ast.parse(path.read_text()))}
    assert targets == {"wamrt.settings", "wamrt.impedance_rules", "wamrt.trajectory_settings"}, targets


PRIVATE = re.compile(r"(?<![\w.])(\w+(?:\.\w+)*)\.(_[a-z]\w*)")
PRIVATE_BY_NAME = re.compile(r"\b(?:getattr|setattr|hasattr)\(\s*[^,]+,\s*[\"'](_[a-z]\w*)")


def test_no_module_touches_another_objects_private_attributes() -> None:
    hits = []
    for _, path in _modules():
        for n, line in enumerate(path.read_text().splitlines(), 1):
            code = line.split("#", 1)[0]
            for m in PRIVATE.finditer(code):
                owner, attr = m.group(1), m.group(2)
                if owner.split(".")[0] in ("self", "cls") and owner.count(".") == 0:
                    continue
                if attr in NAMEDTUPLE_API or (attr.startswith("__") and attr.endswith("__")):
                    continue
                hits.append(f"{path.relative_to(ROOT)}:{n}: {owner}.{attr}")
            hits += [f"{path.relative_to(ROOT)}:{n}: {m.group(0)}" for m in PRIVATE_BY_NAME.finditer(code)]
    assert not hits, "\n".join(hits)
