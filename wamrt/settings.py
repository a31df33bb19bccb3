"""The configuration library at the bottom of the project: TOML tables into msgspec Structs.

Settings types derive from :class:`Settings` (a frozen ``msgspec.Struct`` that forbids unknown fields) and
live with what they configure (``wamrt.control.settings``, ``wamrt.estimation.settings``,
``wamrt.trajectory_settings``, the process and scenario sections in :mod:`wamrt.config`), in modules mypyc
does not compile: mypyc strips the annotations msgspec reads. :func:`load` is ``msgspec.convert`` with the
project's rules: every key has a default; an unknown key, a wrong type or a value a type's
``__post_init__`` refuses is a :class:`ConfigError` naming the key path (``loop.rate_hz``,
``observer.hosm.L[1]``); non-finite numbers are refused. :func:`problems` lists every such error of a
table instead of the first (``wamrt config --check``). This module imports nothing of the project's.
"""

from __future__ import annotations

import dataclasses
import math
import re
import tomllib
import typing
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TypeVar

import msgspec
from msgspec import inspect as mi

T = TypeVar("T")


class ConfigError(ValueError):
    """A bad configuration or scenario: the message names the key and the reason, one line per problem."""

    @property
    def problems(self) -> list[str]:
        return str(self).splitlines()

    def within(self, prefix: str) -> ConfigError:
        """The same problems, each line prefixed (``"FILE: "``)."""
        return ConfigError("\n".join(prefix + p for p in self.problems))


def raise_problems(found: Sequence[str]) -> None:
    """Raise the problems found, if any, as one ConfigError (one line each)."""
    if found:
        raise ConfigError("\n".join(found))


class Settings(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """Base of every settings type: frozen, unknown fields forbidden (inherited by subclasses)."""


def replace(obj: T, **changes: Any) -> T:
    """A copy of settings ``obj`` (a Struct or a dataclass) with ``changes``."""
    if isinstance(obj, msgspec.Struct):
        return msgspec.structs.replace(obj, **changes)
    return dataclasses.replace(obj, **changes)  # type: ignore[type-var]


def load(table: Any, tp: type[T], section: str = "", base: T | None = None) -> T:
    """``tp`` from a TOML table; keys missing keep the defaults, or ``base``'s values (a key given replaces
    ``base``'s value whole). ``section`` is the table's key path in the file, for the messages."""
    if not isinstance(table, dict):
        raise ConfigError(f"{section or 'table'}: expected a table, got {table!r}")
    _walk(table, mi.type_info(tp), section)
    if base is not None:
        table = {**_fields(base), **table}
    try:
        return msgspec.convert(table, tp)
    except msgspec.ValidationError as e:
        raise _translate(e, table, tp, section) from None


def problems(table: Any, tp: type, section: str = "") -> list[str]:
    """Every error :func:`load` would raise for ``table`` as ``tp`` (empty: it loads), one line each naming
    its key path: unknown keys, and each key's value checked on its own (nested tables key by key); the
    checks across the keys of one table (a type's ``__post_init__``) only when each key alone passes."""
    if not isinstance(table, dict):
        return [f"{section or 'table'}: expected a table, got {table!r}"]
    record = _record(mi.type_info(tp))
    if record is None:
        return _first_problem(table, tp, section)
    fields = {f.name: f.type for f in record.fields}
    found: list[str] = []
    for key, value in table.items():
        path = _join(section, str(key))
        if key not in fields:
            found.append(f"unknown key {path!r} (known: {', '.join(fields)})")
            continue
        inner = _record(fields[key])
        if inner is not None and isinstance(value, dict):
            found += problems(value, inner.cls, path)
        else:
            found += _first_problem({key: value}, tp, section)
    return found or _first_problem(table, tp, section)


def _first_problem(table: dict[str, Any], tp: type, section: str) -> list[str]:
    try:
        load(table, tp, section)
    except ConfigError as e:
        return [str(e)]
    return []


def to_table(obj: Any) -> Any:
    """Settings as a TOML-serialisable table (tuples become lists; None, which TOML lacks, is dropped)."""

    def clean(v: Any) -> Any:
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items() if x is not None}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return clean(msgspec.to_builtins(obj))


def load_toml(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as e:
        raise ConfigError(f"{p}: no such file") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}") from e


# -- internals ---------------------------------------------------------------------------------------------


def _fields(obj: Any) -> dict[str, Any]:
    if isinstance(obj, msgspec.Struct):
        return msgspec.structs.asdict(obj)
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def _join(path: str, part: str | int) -> str:
    if isinstance(part, int):
        return f"{path}[{part}]"
    return f"{path}.{part}" if path else part


def _record(info: mi.Type) -> mi.StructType | mi.DataclassType | None:
    """The Struct or dataclass an (optional) type is, if any."""
    if isinstance(info, mi.UnionType):
        records = [t for t in info.types if isinstance(t, mi.StructType | mi.DataclassType)]
        return records[0] if len(records) == 1 else None
    return info if isinstance(info, mi.StructType | mi.DataclassType) else None


def _walk(value: Any, info: mi.Type | None, path: str) -> None:
    """Refuse non-finite numbers and unknown keys (msgspec ignores a dataclass's unknown keys) before the
    conversion, so the messages name the key."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{path}: must be finite, got {value!r}")
    record = _record(info) if info is not None else None
    if isinstance(value, dict):
        fields = {f.name: f.type for f in record.fields} if record is not None else None
        for k, v in value.items():
            if fields is not None and k not in fields:
                raise ConfigError(f"unknown key {_join(path, k)!r} (known: {', '.join(fields)})")
            _walk(v, fields.get(k) if fields is not None else None, _join(path, str(k)))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            item = None
            if isinstance(info, mi.TupleType) and i < len(info.item_types):
                item = info.item_types[i]
            elif isinstance(info, mi.VarTupleType | mi.ListType):
                item = info.item_type
            _walk(v, item, _join(path, i))


_AT = re.compile(r"(.*) - at `\$(.*)`", re.S)
_PART = re.compile(r"\.([^.\[]+)|\[(\d+)\]")
_WHAT = {
    "float": "a number",
    "int": "an integer",
    "bool": "true or false",
    "str": "a string",
    "array": "a list",
    "object": "a table",
}


def _translate(e: msgspec.ValidationError, table: dict[str, Any], tp: type, section: str) -> ConfigError:
    """msgspec's message (``Expected `float`, got `str` - at `$.a.x```) in the project's words."""
    if isinstance(e.__cause__, ConfigError):  # a __post_init__ that names its key itself
        return ConfigError(str(e.__cause__))
    m = _AT.fullmatch(str(e))
    reason, at = (m.group(1), m.group(2)) if m else (str(e), "")
    parts: list[str | int] = [int(i) if i else str(k) for k, i in _PART.findall(at)]
    key, value = section, table
    info: mi.Type | None = mi.type_info(tp)
    owner: tuple[type, str] | None = None
    for p in parts:
        key = _join(key, p)
        value = _step(value, p)
        record = _record(info) if info is not None else None
        owner = (record.cls, p) if record is not None and isinstance(p, str) else None
        info = _child(info, p)
    key = key or "table"
    if e.__cause__ is not None:  # any other error of a __post_init__
        return ConfigError(f"{key}: {e.__cause__}")
    if n := re.fullmatch(r"Expected `array` of length (\d+), got (\d+)", reason):
        return ConfigError(f"{key}: expected {n.group(1)} values, got {n.group(2)}")
    if n := re.fullmatch(r"Expected `([^`]+)`, got `[^`]+`", reason):
        wanted = [_WHAT.get(w, w) for w in n.group(1).split(" | ") if w != "null"]
        return ConfigError(f"{key}: expected {' or '.join(wanted)}, got {value!r}")
    if reason.startswith("Invalid enum value") and isinstance(info, mi.LiteralType):
        choices = _declared_choices(owner) or info.values
        return ConfigError(f"{key}: expected one of {', '.join(map(repr, choices))}, got {value!r}")
    return ConfigError(f"{key}: {reason}")


def _declared_choices(owner: tuple[type, str] | None) -> tuple[Any, ...]:
    """A ``Literal`` field's values in the order written (msgspec's inspection sorts them)."""
    if owner is None:
        return ()
    hint = typing.get_type_hints(owner[0]).get(owner[1])
    for t in (hint, *typing.get_args(hint)):
        if typing.get_origin(t) is typing.Literal:
            return typing.get_args(t)
    return ()


def _step(value: Any, part: str | int) -> Any:
    try:
        return value[part]
    except (KeyError, IndexError, TypeError):
        return None


def _child(info: mi.Type | None, part: str | int) -> mi.Type | None:
    if isinstance(info, mi.UnionType):
        info = next((t for t in info.types if not isinstance(t, mi.NoneType)), None)
    record = _record(info) if info is not None else None
    if record is not None and isinstance(part, str):
        return next((f.type for f in record.fields if f.name == part), None)
    if isinstance(info, mi.TupleType) and isinstance(part, int) and part < len(info.item_types):
        return info.item_types[part]
    if isinstance(info, mi.VarTupleType | mi.ListType):
        return info.item_type
    return None
