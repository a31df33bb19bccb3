"""``wamrt record``: every ``wam/**`` publication into an MCAP file (Foxglove, PlotJuggler).

One channel per key expression (``wam/wam0/state``, ``wam/wam0/events``, ``wam/wam0/sim/truth``, ...),
message encoding ``json``, schema encoding ``jsonschema`` with the shipped schemas (keys without a schema
get none). Log and publish times are the receive time (Unix epoch, ns). The Zenoh callback only queues the
sample; the file is written by the calling thread.
"""

from __future__ import annotations

import contextlib
import queue
import threading
import time
from pathlib import Path
from typing import Any

from wamrt.api.schemas import schema_for_key, schema_text
from wamrt.api.session import open_session
from wamrt.config import ProcessConfig


def record(
    cfg: ProcessConfig,
    out: str | Path,
    duration_s: float | None = None,
    key: str = "wam/**",
    stop: threading.Event | None = None,
    session: Any = None,
) -> dict[str, Any]:
    """Record until ``duration_s`` elapsed (None: until ``stop`` is set); returns message counts per key."""
    from mcap.writer import CompressionType, Writer

    stop = stop or threading.Event()
    own = session is None
    session = session if session is not None else open_session(cfg, "record")
    q: queue.SimpleQueue[tuple[int, str, bytes]] = queue.SimpleQueue()

    def on_sample(s: Any) -> None:
        q.put((time.time_ns(), str(s.key_expr), s.payload.to_bytes()))

    counts: dict[str, int] = {}
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    sub = session.declare_subscriber(key, on_sample)
    t_end = None if duration_s is None else time.monotonic() + duration_s
    try:
        with path.open("wb") as f:
            w = Writer(f, compression=CompressionType.ZSTD)
            w.start(profile="", library="wamrt")
            schema_ids: dict[str, int] = {}
            channels: dict[str, int] = {}
            try:
                while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
                    try:
                        t_ns, k, data = q.get(timeout=0.1)
                    except queue.Empty:
                        continue
                    ch = channels.get(k)
                    if ch is None:
                        name = schema_for_key(k)
                        sid = 0
                        if name is not None:
                            if name not in schema_ids:
                                schema_ids[name] = w.register_schema(
                                    name=name, encoding="jsonschema", data=schema_text(name).encode()
                                )
                            sid = schema_ids[name]
                        ch = channels[k] = w.register_channel(topic=k, message_encoding="json", schema_id=sid)
                    n = counts.get(k, 0)
                    w.add_message(ch, log_time=t_ns, data=data, publish_time=t_ns, sequence=n)
                    counts[k] = n + 1
            finally:
                w.finish()
    finally:
        with contextlib.suppress(Exception):
            sub.undeclare()
        if own:
            session.close()
    return {"out": str(path), "messages": counts}
