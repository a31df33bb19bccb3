"""``wamrt record``: every ``wam/**`` publication into an MCAP file that Foxglove and PlotJuggler open.

The layout (channels, schemas, ``sim/cycles`` as JSON rows, metadata) is ``wamrt.api.recording``'s. Log
and publish times are the receive time (Unix epoch, ns). The Zenoh callback only queues the sample; the
file is written by the calling thread.
"""

from __future__ import annotations

import contextlib
import json
import queue
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from wamrt.api import recording
from wamrt.api.payloads import parse_cycles
from wamrt.api.provenance import provenance
from wamrt.api.session import open_session
from wamrt.config import ProcessConfig

STATUS_KEY = "wam/*/rpc/get"
"""Asked once at the start for ``daemon_status`` (every daemon on the network answers)."""
STATUS_ATTEMPTS = 3
CHUNK_SIZE = 1024 * 1024
"""Bytes of messages per MCAP chunk (compressed and indexed together; a recorder killed without its
``finish`` loses the chunk it was filling)."""
STATUS_TIMEOUT_S = 2.0


class McapRecorder:
    """An MCAP writer laid out as ``wamrt.api.recording`` says: each schema and each channel registered
    once, at the first message that needs it."""

    def __init__(
        self,
        stream: IO[bytes],
        metadata: Mapping[str, Mapping[str, str]] | None = None,
        chunk_size: int = CHUNK_SIZE,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        from wamrt.api.provenance import wamrt_version

        self._w = Writer(stream, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._w.start(profile="", library=f"wamrt {wamrt_version()}")
        for name, data in (metadata or {}).items():
            self._w.add_metadata(name, dict(data))
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._published: dict[str, int] = {}
        self.messages: dict[str, int] = {}
        """MCAP messages written, per key (a ``sim/cycles`` batch writes one per row)."""
        self.skipped: dict[str, int] = {}
        """Samples not written, per key: RPC keys, non-JSON payloads, malformed ``sim/cycles`` batches."""

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._w.add_metadata(name, dict(data))

    def _channel(self, key: str) -> int:
        ch = self._channels.get(key)
        if ch is None:
            name = recording.schema_name(key)
            sid = self._schemas.get(name)
            if sid is None:
                sid = self._schemas[name] = self._w.register_schema(
                    name=name, encoding=recording.JSONSCHEMA, data=recording.schema_data(name)
                )
            ch = self._channels[key] = self._w.register_channel(
                topic=key, message_encoding=recording.JSON, schema_id=sid
            )
        return ch

    def _skip(self, key: str) -> None:
        self.skipped[key] = self.skipped.get(key, 0) + 1

    def add(self, received_ns: int, key: str, data: bytes) -> None:
        """One Zenoh sample received at ``received_ns`` (Unix epoch, ns)."""
        if recording.is_rpc_key(key):
            self._skip(key)
            return
        if recording.is_cycles_key(key):
            try:
                rows = parse_cycles(data)
            except ValueError:
                self._skip(key)
                return
            times = recording.row_log_times(rows, received_ns)
            messages = [(t, recording.row_message(r)) for t, r in zip(times, rows, strict=True)]
        else:
            if recording.schema_name(key) == recording.ANY_JSON_SCHEMA:
                try:
                    json.loads(data)
                except ValueError:
                    self._skip(key)
                    return
            messages = [(received_ns, data)]
        ch = self._channel(key)
        # The MCAP sequence is the Zenoh publication's number on the key: rows of one batch share it.
        seq = self._published.get(key, 0)
        self._published[key] = seq + 1
        for t_ns, msg in messages:
            self._w.add_message(ch, log_time=t_ns, data=msg, publish_time=t_ns, sequence=seq)
        self.messages[key] = self.messages.get(key, 0) + len(messages)

    def finish(self) -> None:
        self._w.finish()


def config_metadata(cfg: ProcessConfig) -> dict[str, str]:
    """``config``: the effective configuration as TOML, ``[zenoh]`` credentials redacted."""
    import tomli_w

    return {"format": "toml", "toml": tomli_w.dumps(recording.redacted_table(cfg.to_table()))}


def _ask_status(session: Any, done: threading.Event, out: queue.SimpleQueue[dict[str, str]]) -> None:
    """Every daemon's ``rpc/get`` reply, by key (a few attempts: the session may still be connecting)."""
    for _ in range(STATUS_ATTEMPTS):
        replies: dict[str, str] = {}
        with contextlib.suppress(Exception):
            for r in session.get(STATUS_KEY, timeout=STATUS_TIMEOUT_S):
                if r.ok is not None:
                    replies[str(r.ok.key_expr)] = r.ok.payload.to_bytes().decode("utf-8", "replace")
        if replies:
            out.put(replies)
            return
        if done.wait(0.5):
            return


def record(
    cfg: ProcessConfig,
    out: str | Path,
    duration_s: float | None = None,
    key: str = "wam/**",
    stop: threading.Event | None = None,
    session: Any = None,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Record until ``duration_s`` elapsed (None: until ``stop`` is set). ``argv``: the command line for
    the metadata (default ``sys.argv``). Returns ``{"out", "messages": {key: n}, "skipped": {key: n}}``."""
    stop = stop or threading.Event()
    own = session is None
    session = session if session is not None else open_session(cfg, "record")
    q: queue.SimpleQueue[tuple[int, str, bytes]] = queue.SimpleQueue()

    def on_sample(s: Any) -> None:
        q.put((time.time_ns(), str(s.key_expr), s.payload.to_bytes()))

    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        recording.METADATA_PROVENANCE: {**provenance(argv), "key": key},
        recording.METADATA_CONFIG: config_metadata(cfg),
    }
    sub = session.declare_subscriber(key, on_sample)
    done = threading.Event()
    status: queue.SimpleQueue[dict[str, str]] = queue.SimpleQueue()
    asker = threading.Thread(target=_ask_status, args=(session, done, status), daemon=True)
    asker.start()
    t_end = None if duration_s is None else time.monotonic() + duration_s
    try:
        with path.open("wb") as f:
            rec = McapRecorder(f, meta)
            try:
                while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
                    with contextlib.suppress(queue.Empty):
                        rec.add_metadata(recording.METADATA_DAEMON_STATUS, status.get_nowait())
                    try:
                        t_ns, k, data = q.get(timeout=0.1)
                    except queue.Empty:
                        continue
                    rec.add(t_ns, k, data)
            finally:
                rec.finish()
    finally:
        done.set()
        with contextlib.suppress(Exception):
            sub.undeclare()
        asker.join(timeout=STATUS_TIMEOUT_S + 1.0)
        if own:
            session.close()
    return {"out": str(path), "messages": rec.messages, "skipped": rec.skipped}
