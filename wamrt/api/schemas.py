"""The JSON Schemas (draft 2020-12) of every Zenoh payload, shipped in ``wamrt/schemas/``."""

from __future__ import annotations

import functools
import json
from importlib import resources
from typing import Any

TOPIC_SCHEMAS = {"state": "state", "events": "events", "sim/truth": "sim_truth"}
"""Publication suffix under ``wam/<arm>/`` -> schema name."""


def schema_names() -> list[str]:
    files = resources.files("wamrt").joinpath("schemas").iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".json"))


@functools.cache
def schema_text(name: str) -> str:
    return resources.files("wamrt").joinpath("schemas", f"{name}.json").read_text(encoding="utf-8")


def load_schema(name: str) -> dict[str, Any]:
    """Schema ``name`` (state, events, sim_truth, rpc_<rpc>_request, rpc_<rpc>_reply, rpc_error)."""
    s: dict[str, Any] = json.loads(schema_text(name))
    return s


def schema_for_key(key: str) -> str | None:
    """The schema name of a publication key (``wam/<arm>/state`` -> ``state``), or None."""
    parts = key.split("/", 2)
    if len(parts) < 3 or parts[0] != "wam":
        return None
    return TOPIC_SCHEMAS.get(parts[2])
