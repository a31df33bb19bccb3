"""A configuration or scenario file checked whole, the way every command reads one.

:mod:`wamrt.config` checks what its schema holds (types, names, ranges); the ``[controller]`` and
``[observer]`` sub-tables belong to the factories (``wamrt.control.factory``, ``wamrt.estimation.factory``),
above it, so this module, above both, adds their checks: every ``[controller.<name>]`` table against its
settings type, the ``[observer]`` table's kind, flat keys and per-kind sub-tables. With ``artifacts`` the
files the daemon loads at start (``daemon.model``, ``daemon.compensator``) are loaded too. Every problem is
reported, not only the first: one ConfigError, one line per problem, each naming the file and the key path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from wamrt.config import (
    ProcessConfig,
    Scenario,
    config_from_table,
    config_problems,
    load_toml,
    scenario_from_table,
)
from wamrt.control.factory import ControllerTables
from wamrt.estimation.factory import KINDS, OBSERVER_SETTINGS, observer_settings
from wamrt.settings import ConfigError, problems


def controller_problems(table: Any) -> list[str]:
    """The problems of a ``[controller]`` table (one sub-table per controller name, and ``move``)."""
    return problems(table, ControllerTables, "controller") if isinstance(table, dict) else []


def observer_problems(table: Any) -> list[str]:
    """The problems of an ``[observer]`` table: ``kind``, the flat keys (settings of that kind), each
    per-kind sub-table, then what the factory sees when it merges them."""
    if not isinstance(table, dict):
        return []
    flat = dict(table)
    kind = flat.pop("kind", "hosm")
    found: list[str] = []
    if kind not in KINDS:
        found.append(f"observer.kind: expected one of {', '.join(map(repr, KINDS))}, got {kind!r}")
    subs = {name: flat.pop(name) for name in KINDS if name in flat}
    if kind in KINDS:
        found += problems(flat, OBSERVER_SETTINGS[kind], "observer")
    for name, sub in subs.items():
        found += problems(sub, OBSERVER_SETTINGS[name], f"observer.{name}")
    if not found:
        for name in KINDS:
            try:
                observer_settings(name, table)
            except ConfigError as e:
                found += [p for p in e.problems if p not in found]
    return found


def artifact_problems(cfg: ProcessConfig) -> list[str]:
    """Whether the daemon's nominal model and compensator load (``daemon.model``, ``daemon.compensator``)."""
    from wamrt.compensator.artifacts import DEFAULT_NETWORK_PATH, resolve_params
    from wamrt.compensator.network import NeuralCompensator
    from wamrt.model.model import PlanarWamModel

    found: list[str] = []
    try:
        PlanarWamModel.from_params(resolve_params(cfg.daemon.model))
    except (OSError, ValueError, KeyError, TypeError) as e:
        found.append(f"daemon.model: cannot load {cfg.daemon.model!r}: {e}")
    if cfg.daemon.compensator:
        path = DEFAULT_NETWORK_PATH if cfg.daemon.compensator == "default" else Path(cfg.daemon.compensator)
        try:
            NeuralCompensator.from_json(path)
        except (OSError, ValueError, KeyError, TypeError) as e:
            found.append(f"daemon.compensator: cannot load {cfg.daemon.compensator!r}: {e}")
    if cfg.daemon.gravity_calibration:
        from wamrt.gravity.calfile import load_calibration

        try:
            load_calibration(cfg.daemon.gravity_calibration)
        except ConfigError as e:
            found.append(str(e))
    return found


def config_table_problems(table: Any, artifacts: bool = False) -> list[str]:
    """Every problem of a process configuration table (see the module doc)."""
    found = config_problems(table)
    if isinstance(table, dict):
        found += controller_problems(table.get("controller"))
        found += observer_problems(table.get("observer"))
    if not found and artifacts:
        found += artifact_problems(config_from_table(table))
    return found


def scenario_table_problems(table: Any) -> list[str]:
    """Every problem of a scenario table, its ``[controller]`` and ``[observer]`` tables included."""
    found = problems(table, Scenario)
    if isinstance(table, dict):
        found += controller_problems(table.get("controller"))
        found += observer_problems(table.get("observer"))
    return found


def load_config(path: str | Path | None, artifacts: bool = False) -> ProcessConfig:
    """The process configuration in ``path`` (None: the defaults), every problem a ConfigError naming
    ``path``; ``artifacts``: also load the daemon's model and compensator files."""
    if path is None:
        cfg, found = ProcessConfig(), []
        if artifacts:
            found = artifact_problems(cfg)
        _raise(found, "defaults")
        return cfg
    table = load_toml(path)
    _raise(config_table_problems(table, artifacts), str(path))
    return config_from_table(table)


def load_scenario(path: str | Path | None) -> Scenario:
    """The scenario in ``path`` (None: the built-in paper scenario), checked like a configuration."""
    if path is None:
        return Scenario()
    table = load_toml(path)
    _raise(scenario_table_problems(table), str(path))
    return scenario_from_table(table)


def _raise(found: list[str], where: str) -> None:
    if found:
        raise ConfigError("\n".join(f"{where}: {p}" for p in found))
