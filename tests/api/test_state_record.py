"""One declaration of the state (``wamrt.wire.state.Snapshot``) and every form derived from it: the JSON
message (dict and fast bytes), the shared-memory record, the published schema, the dashboard's decoding.
A field added to the declaration appears in all of them with no other change."""

from __future__ import annotations

import json
import math
import typing
from typing import Annotated, Any, NamedTuple

import jsonschema
import pytest

from wamrt.api.schemas import load_schema
from wamrt.api.shm_ring import RingReader, RingWriter
from wamrt.control.impedance import ImpedanceParams
from wamrt.wire.state import LAYOUT, SCHEMA_PATH, F, Snapshot, StateLayout, observer_json

GAINS = {"L": [1.5, 2.5], "g0": [3.25, 4.75]}


def _values(layout: StateLayout, record: type) -> dict[str, Any]:
    """A value per field, all different, in the field's kind."""
    out: dict[str, Any] = {}
    for i, f in enumerate(layout.in_record):
        v = 1.0 + i / 8.0
        if f.kind == "float":
            out[f.name] = v
        elif f.kind == "int":
            out[f.name] = 10 + i
        elif f.kind == "str":
            out[f.name] = f.meta.enum[i % len(f.meta.enum)] if f.meta.enum else f"text {i}"
        elif f.kind == "vec2":
            out[f.name] = (v, -v)
        elif f.kind == "bool2":
            out[f.name] = (True, False)
        elif f.kind == "gains":
            out[f.name] = dict(GAINS)
        else:
            out[f.name] = ImpedanceParams(
                (v, 0.0, 0.0, v), (2 * v, 0.5, 0.5, 2 * v), (3 * v, 0.0, 0.0, 3 * v)
            )
    return out


def _at(msg: dict[str, Any], path: tuple[str, ...]) -> Any:
    for part in path:
        msg = msg[part]
    return msg


def _expected(f: Any, v: Any) -> Any:
    if f.kind == "vec2" or f.kind == "bool2":
        return list(v)
    if f.kind == "impedance":
        return {k: [list(getattr(v, k)[:2]), list(getattr(v, k)[2:])] for k in ("M_d", "B_d", "K_d")}
    return v


def _check_every_form(layout: StateLayout, record: type) -> None:
    values = _values(layout, record)
    snap = record(**values)
    p99, dropped = 7.5, 3
    raw = layout.encode(snap, observer_json(GAINS), p99, dropped)
    msg = json.loads(raw)
    assert msg == layout.message(snap, GAINS, period_error_us_p99=p99, telemetry_dropped=dropped)
    published = {"period_error_us_p99": p99, "telemetry_dropped": dropped}
    for f in layout.fields:
        v = published[f.name] if f.published else values[f.name]
        assert _at(msg, f.path) == _expected(f, v), f.name
    # the schema has every field where the message has it, and the message validates
    schema = layout.schema()
    jsonschema.validate(msg, schema)
    for f in layout.fields:
        node = schema
        for part in f.path:
            node = node["properties"][part]
        assert f.meta.doc in node["description"], f.name
    # the dashboard's decoding finds every number under its flat name
    flat = layout.flatten(msg)
    assert set(flat) == set(layout.flat_names())
    for f in layout.fields:
        if f.kind in ("float", "int"):
            assert flat[f.path[-1]] == float(published[f.name] if f.published else values[f.name])


def test_every_field_of_the_declaration_reaches_every_form() -> None:
    _check_every_form(LAYOUT, Snapshot)


def test_the_shared_memory_record_carries_every_field() -> None:
    values = _values(LAYOUT, Snapshot)
    snaps = [Snapshot(**{**values, "seq": k, "fault": "" if k % 2 else "estop"}) for k in range(1, 6)]
    w = RingWriter(16)
    r = RingReader(w.name, untrack=False)
    try:
        for s in snaps:
            w.put(s)
        got = r.read_new()
    finally:
        r.close()
        w.close()
    assert got == snaps  # every field, the strings through the text slots, the gains by their layout


def test_the_published_schema_file_is_the_derived_one() -> None:
    """``wamrt/schemas/state.json`` is written by ``python -m wamrt.wire.state``; it must not drift."""
    assert json.loads(SCHEMA_PATH.read_text()) == LAYOUT.schema()
    assert load_schema("state") == LAYOUT.schema()


def test_a_new_field_needs_one_declaration() -> None:
    """A record with one more field (here in the loop object): every derived form carries it."""
    hints = typing.get_type_hints(Snapshot, include_extras=True)
    fields = [(name, hints[name]) for name in Snapshot._fields]
    fields.append(
        ("stiffness_hat", Annotated[float, F("estimated surface stiffness", "N/m", json="loop.k_hat")])
    )
    extended = NamedTuple("Extended", fields)  # type: ignore[misc]
    layout = StateLayout(extended)
    assert [f.name for f in layout.in_record][-1] == "stiffness_hat"
    assert layout.body.size == LAYOUT.body.size + 8
    _check_every_form(layout, extended)
    assert "k_hat" in layout.flat_names()
    assert "k_hat" in layout.schema()["properties"]["loop"]["required"]


def test_non_finite_numbers_are_null_and_a_missing_p99_too() -> None:
    values = _values(LAYOUT, Snapshot)
    snap = Snapshot(**{**values, "tank_j": math.nan, "f_hat": (math.inf, 1.0), "t_irregular": -math.inf})
    msg = json.loads(LAYOUT.encode(snap, observer_json({}), None, 0))
    assert msg["tank"] is None and msg["f_hat"] == [None, 1.0] and msg["loop"]["t_irregular"] is None
    assert msg["loop"]["period_error_us_p99"] is None and msg["observer"] == {}
    jsonschema.validate(msg, LAYOUT.schema())


def test_a_field_without_metadata_or_with_an_unknown_type_is_refused() -> None:
    class Bare(NamedTuple):
        t: float

    with pytest.raises(TypeError, match="no F"):
        StateLayout(Bare)

    class Odd(NamedTuple):
        t: Annotated[complex, F("a complex number")]

    with pytest.raises(TypeError, match="no encoding"):
        StateLayout(Odd)
