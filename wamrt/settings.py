"""The configuration library at the bottom of the project: TOML tables into frozen dataclasses.

Every key has a default; an unknown key or a wrong type is a :class:`ConfigError` naming the key path
(``loop.rate_hz``); non-finite numbers are refused. Settings types live with what they configure (each
factory owns its own: ``wamrt.control.factory``, ``wamrt.estimation.factory``) and the process and scenario
schemas in :mod:`wamrt.config`; this module imports nothing of the project's but the native build's source
lookup.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import sys
import tomllib
import types
import typing
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration or scenario: the message names the key and the reason."""


def _coerce(value: Any, tp: Any, key: str) -> Any:
    origin = typing.get_origin(tp)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ConfigError(f"{key}: expected a number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{key}: expected an integer, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}: expected true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, list | tuple):
            raise ConfigError(f"{key}: expected a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ConfigError(f"{key}: expected {len(args)} values, got {len(value)}")
        return tuple(_coerce(v, a, f"{key}[{i}]") for i, (v, a) in enumerate(zip(value, args, strict=True)))
    if origin in (typing.Union, types.UnionType):
        members = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        errors = []
        for a in members:
            try:
                return _coerce(value, a, key)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(errors[0])
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ConfigError(f"{key}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if not isinstance(value, dict):
            raise ConfigError(f"{key}: expected a table, got {value!r}")
        return build_dataclass(tp, value, key)
    return value


def field_types(cls: type) -> dict[str, Any]:
    """The declared type of every field of dataclass ``cls``.

    A class compiled by mypyc (``wamrt.native``) keeps only runtime classes in ``__annotations__``
    (``tuple[float, float]`` becomes ``type``), so its annotations are read from the source it was compiled
    from and evaluated in its module's namespace."""
    hints = typing.get_type_hints(cls)
    module = sys.modules.get(cls.__module__)
    path = str(getattr(module, "__file__", "") or "")
    if module is None or path.endswith(".py") or not any(h is type for h in hints.values()):
        return hints
    from wamrt.native import source_path

    tree = ast.parse(source_path(cls.__module__).read_text())
    node = next(n for n in ast.walk(tree) if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
    namespace = dict(vars(module))
    return {
        a.target.id: eval(ast.unparse(a.annotation), namespace)  # the class's own source, not input
        for a in node.body
        if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
    }


def build_dataclass(cls: type[T], table: dict[str, Any], section: str, base: T | None = None) -> T:
    """Build dataclass ``cls`` from a TOML table; keys missing keep the defaults (or ``base``'s values).

    Unknown keys and wrong types raise ConfigError naming ``section.key``. Non-finite floats are rejected.
    """
    hints = field_types(cls)
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    values: dict[str, Any] = {}
    for key, value in table.items():
        full = f"{section}.{key}" if section else key
        if key not in names:
            raise ConfigError(f"unknown key {full!r}")
        v = _coerce(value, hints[key], full)
        if isinstance(v, float) and not math.isfinite(v):
            raise ConfigError(f"{full}: must be finite, got {v!r}")
        values[key] = v
    if base is not None:
        return dataclasses.replace(base, **values)  # type: ignore[type-var]
    return cls(**values)


def dataclass_to_table(obj: Any) -> dict[str, Any]:
    """A dataclass as a TOML-serialisable table (tuples become lists, None dropped)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is None:
            continue
        if dataclasses.is_dataclass(v):
            out[f.name] = dataclass_to_table(v)
        elif isinstance(v, tuple):
            out[f.name] = [list(x) if isinstance(x, tuple) else x for x in v]
        else:
            out[f.name] = v
    return out


def load_toml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as e:
        raise ConfigError(f"{p}: no such file") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from e
