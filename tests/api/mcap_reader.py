"""Reading an MCAP recording back (the tests' oracle for ``wamrt record``)."""

from __future__ import annotations

from pathlib import Path


def read_mcap(path: str | Path) -> list[tuple[str, str | None, bytes]]:
    """(topic, schema name, payload) of every message in an MCAP file."""
    from mcap.reader import make_reader

    out = []
    with Path(path).open("rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            out.append((channel.topic, schema.name if schema is not None else None, message.data))
    return out
