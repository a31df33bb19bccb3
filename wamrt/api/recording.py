"""The layout of a wamrt MCAP recording, shared by ``wamrt record`` and ``wamrt replay``.

- every channel has message encoding ``json`` and a ``jsonschema`` schema (PlotJuggler refuses a channel
  without one; Foxglove shows the schema's fields): ``state``, ``events`` and ``sim/truth`` with the
  shipped schemas of their payloads, a key without one with ``any_json`` (an empty schema: any JSON);
- ``sim/cycles`` (binary batches on Zenoh) becomes one JSON message per row (``sim_cycles`` schema, the
  field names of ``sim/truth``), so the per-cycle ground truth plots next to ``state`` in Foxglove and
  PlotJuggler. A row's log and publish time is the batch's receive time minus the row's age in the batch
  (``t_mono`` of the batch's last row minus its own): the last row gets the receive time, the others their
  own spacing. The MCAP ``sequence`` of every row is the number of the batch it came in, so the replay
  packs the same rows into the same binary payloads;
- RPC keys (a ``rpc`` segment) are neither recorded nor replayed: they are requests, not telemetry;
- metadata records ``wamrt`` (``provenance``), ``config`` (the recorder's effective configuration as
  TOML, credentials redacted) and, when the daemon answered ``rpc/get`` during the recording,
  ``daemon_status`` (each daemon's reply, JSON text by its key).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from wamrt.api.payloads import CYCLE_COLUMNS, cycles_payload, dumps
from wamrt.api.schemas import schema_for_key, schema_text

JSON = "json"
"""Message encoding of every channel (mcap ``well_known.MessageEncoding.JSON``)."""
JSONSCHEMA = "jsonschema"
"""Schema encoding of every schema (mcap ``well_known.SchemaEncoding.JSONSchema``)."""
CYCLES_SCHEMA = "sim_cycles"
ANY_JSON_SCHEMA = "any_json"
ANY_JSON_TEXT = json.dumps(
    {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "any JSON",
        "description": "a key without a shipped wamrt schema: any JSON value",
    },
    indent=2,
)
METADATA_PROVENANCE = "wamrt"
METADATA_CONFIG = "config"
METADATA_DAEMON_STATUS = "daemon_status"
REDACTED = "<redacted>"

CYCLE_FIELDS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("t_mono", ("t_mono",)),
    ("t", ("t",)),
    ("q", ("q_1", "q_2")),
    ("qd", ("qd_1", "qd_2")),
    ("x", ("x_1", "x_2")),
    ("xd", ("xd_1", "xd_2")),
    ("f_contact", ("f_1", "f_2")),
    ("penetration", ("penetration",)),
)
"""Field of a recorded ``sim/cycles`` row -> the ``payloads.CYCLE_COLUMNS`` it holds (one: a number,
two: an [x, z] or [q1, q2] vector)."""
_FIELD_INDEX = tuple((name, tuple(CYCLE_COLUMNS.index(c) for c in cols)) for name, cols in CYCLE_FIELDS)


def is_rpc_key(key: str) -> bool:
    """A request key (``wam/<arm>/rpc/<name>``, ``wam/<arm>/sim/rpc/pendant``): not telemetry."""
    return "rpc" in key.split("/")


def is_cycles_key(key: str) -> bool:
    parts = key.split("/")
    return len(parts) == 4 and parts[0] == "wam" and parts[2:] == ["sim", "cycles"]


def schema_name(key: str) -> str:
    """The schema of ``key``'s channel in a recording."""
    if is_cycles_key(key):
        return CYCLES_SCHEMA
    return schema_for_key(key) or ANY_JSON_SCHEMA


def schema_data(name: str) -> bytes:
    return (ANY_JSON_TEXT if name == ANY_JSON_SCHEMA else schema_text(name)).encode()


def _fields(row: Sequence[float]) -> dict[str, Any]:
    return {name: row[idx[0]] if len(idx) == 1 else tuple(row[i] for i in idx) for name, idx in _FIELD_INDEX}


def row_message(row: Sequence[float]) -> bytes:
    """A ``sim/cycles`` row (``CYCLE_COLUMNS`` order) as its recorded JSON message (``sim_cycles``)."""
    return dumps(_fields(row))


def row_from_message(data: bytes) -> tuple[float, ...]:
    """A recorded ``sim_cycles`` message back into its row (``CYCLE_COLUMNS`` order; null -> NaN).
    ValueError on a message of another shape."""
    try:
        msg = json.loads(data)
        out = [math.nan] * len(CYCLE_COLUMNS)
        for name, idx in _FIELD_INDEX:
            v = msg[name]
            vals = [v] if len(idx) == 1 else list(v)
            if len(vals) != len(idx):
                raise ValueError(f"{name}: expected {len(idx)} numbers")
            for i, a in zip(idx, vals, strict=True):
                out[i] = math.nan if a is None else float(a)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"not a recorded sim/cycles row: {e}") from None
    return tuple(out)


class _RowTruth(NamedTuple):
    """The attributes of an emulator ``Truth`` that ``payloads.cycles_payload`` packs."""

    t: float
    q: tuple[float, float]
    qd: tuple[float, float]
    x: tuple[float, float]
    xd: tuple[float, float]
    f_contact: tuple[float, float]
    penetration: float


def batch_payload(rows: Iterable[Sequence[float]]) -> bytes:
    """The binary ``sim/cycles`` payload of these rows (``CYCLE_COLUMNS`` order), packed by
    ``payloads.cycles_payload`` itself so the layout has one definition."""
    batch = []
    for r in rows:
        f = _fields(r)
        t_mono = f.pop("t_mono")
        batch.append((t_mono, _RowTruth(**f)))
    return cycles_payload(batch)


def row_log_times(rows: Sequence[Sequence[float]], received_ns: int) -> list[int]:
    """Log time (ns, the receive clock) of each row of a batch received at ``received_ns``: the last row at
    the receive time, each other one earlier by its ``t_mono`` distance to the last (receive time when a
    ``t_mono`` is not finite)."""
    if not rows:
        return []
    i = CYCLE_COLUMNS.index("t_mono")
    last = rows[-1][i]
    out = []
    for r in rows:
        age = last - r[i]
        out.append(received_ns - round(age * 1e9) if math.isfinite(age) and age >= 0.0 else received_ns)
    return out


def redacted_table(table: Mapping[str, Any]) -> dict[str, Any]:
    """A configuration table with ``[zenoh] username`` and ``password`` replaced (when set): a recording
    is a file people share."""
    out = {k: dict(v) if isinstance(v, Mapping) else v for k, v in table.items()}
    z = out.get("zenoh")
    if isinstance(z, dict):
        for k in ("username", "password"):
            if z.get(k):
                z[k] = REDACTED
    return out
