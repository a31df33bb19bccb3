"""The compiled hot path: the modules the control loop runs every cycle, compiled with mypyc.

The Python sources stay the one source of truth; ``python -m wamrt.native_build`` (run by ``make run`` and
``make test``) compiles them into extension modules next to the sources, which Python then imports in
their place. The build is used only when it is complete and current: if any compiled module's source is
newer than its extension (an edit, a checkout), or the group's shared library is missing, or
``WAMRT_PURE=1`` is set, every module of the group is imported from its source instead. All or nothing,
because compiled modules call each other inside the shared library, past the Python modules.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

GROUP = "wamrt.hotpath"
"""The mypyc group: its shared library is the module ``wamrt.hotpath__mypyc``."""

MODULES: tuple[str, ...] = (
    "wamrt.values",
    "wamrt.wire.modes",
    "wamrt.model.linalg2",
    "wamrt.model.model",
    "wamrt.model.kinematics",
    "wamrt.model.dynamics",
    "wamrt.model.cartesian",
    "wamrt.trajectory",
    "wamrt.estimation.base",
    "wamrt.estimation.differentiators",
    "wamrt.estimation.adaptation",
    "wamrt.estimation.hosm_observer",
    "wamrt.control.impedance",
    "wamrt.control.base",
    "wamrt.control.impedance_tuning",
    "wamrt.control.smc_impedance",
    "wamrt.control.joint_move",
    "wamrt.compensator.network",
    "wamrt.protocol.ids",
    "wamrt.protocol.udp_wire",
    "wamrt.protocol.codec",
    "wamrt.protocol.units",
    "wamrt.protocol.bus",
    "wamrt.protocol.host_driver",
    "wamrt.rt.reference",
    "wamrt.rt.scheduler",
    "wamrt.rt.supervisor",
    "wamrt.rt.sequencer",
    "wamrt.rt.friction_feedforward",
    "wamrt.rt.manager",
    "wamrt.rt.estimator",
    "wamrt.rt.cycle",
    "wamrt.rt.recorder",
    "wamrt.rt.daemon",
    "wamrt.experiment.plant_link",
    "wamrt.experiment.cycle_run",
)
"""Compiled, in dependency order: the loop's, and the lock-step experiments' own per-cycle code (the
in-process plant link, the trace recorder). What stays interpreted: the rarely used controllers and
observers (they still run, interpreted, when selected), the hand-offs and everything off the loop."""

PURE_ENV = "WAMRT_PURE"
"""Set to 1 to import every module of the group from its source."""

ROOT = Path(__file__).resolve().parent.parent


def source_path(module: str, root: Path = ROOT) -> Path:
    return root.joinpath(*module.split(".")).with_suffix(".py")


def extension_path(module: str, root: Path = ROOT) -> Path:
    """Where the compiled module lives (this interpreter's extension suffix)."""
    suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
    parts = module.split(".")
    return root.joinpath(*parts[:-1], parts[-1] + suffix)


def stale_reason(modules: Sequence[str] = MODULES, group: str = GROUP, root: Path = ROOT) -> str | None:
    """Why the compiled group must not be used (None: it is complete and newer than every source)."""
    shared = extension_path(group + "__mypyc", root)
    if not shared.exists():
        return "not built"
    for m in modules:
        ext = extension_path(m, root)
        if not ext.exists():
            return f"{m} not compiled"
        src = source_path(m, root)
        if src.exists() and src.stat().st_mtime > ext.stat().st_mtime:
            return f"{src.relative_to(root)} changed since the build"
    return None


class _SourceFirst(importlib.abc.MetaPathFinder):
    """Finds the group's modules as source files, ahead of the path finder's extension-first order."""

    def __init__(self, modules: Sequence[str], root: Path) -> None:
        self.modules = frozenset(modules)
        self.root = root

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in self.modules:
            return None
        return importlib.util.spec_from_file_location(fullname, source_path(fullname, self.root))


_reason: str | None = "not checked"


def install_guard() -> None:
    """Decide once per process, before any module of the group is imported (``wamrt/__init__``)."""
    global _reason
    pure = os.environ.get(PURE_ENV, "") not in ("", "0")
    _reason = f"{PURE_ENV} is set" if pure else stale_reason()
    if _reason is not None and not any(isinstance(f, _SourceFirst) for f in sys.meta_path):
        sys.meta_path.insert(0, _SourceFirst(MODULES, ROOT))


def status() -> dict[str, object]:
    """``compiled``: whether the loop's modules run compiled in this process, and if not, why not."""
    loaded = [m for m in MODULES if m in sys.modules]
    compiled = [m for m in loaded if not str(getattr(sys.modules[m], "__file__", "")).endswith(".py")]
    return {
        "compiled": _reason is None and len(compiled) == len(loaded),
        "reason": _reason or "",
        "modules": len(MODULES),
    }


def describe() -> str:
    """One line for benchmarks and logs."""
    s = status()
    if s["compiled"]:
        return "compiled (mypyc)"
    hint = "" if s["reason"] == f"{PURE_ENV} is set" else "; run `make native`"
    return f"interpreted ({s['reason']}{hint})"
