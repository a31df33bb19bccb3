"""``wamrt replay``: a recording republished on Zenoh under its own keys, at its own pace.

The session takes the daemon's place on the network (role ``replay``: it listens on ``[zenoh] listen``),
so a dashboard started with the same configuration shows the recording. Messages go out at their log
times (the recorder's receive times) scaled by ``rate``; JSON channels as recorded, byte for byte, with
encoding ``application/json``; the ``sim/cycles`` rows packed back into the binary batches they came in
(rows of one MCAP ``sequence``), each sent when the next batch's first row is due (about one loop period
after its own last row). RPC keys are never republished and no query is answered.

A replay refuses to play while a daemon or an emulator of a recorded arm is alive on the network (its
liveliness token ``wam/<arm>/alive`` or ``wam/<arm>/sim/alive``): recorded and live telemetry on the same
keys would be indistinguishable to an operator.

Before the first message it waits (up to ``wait_s``) until a subscriber of one of its keys is there: a
dashboard or a subscriber started just before connects within a second or two.
"""

from __future__ import annotations

import contextlib
import math
import struct
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from wamrt.api import recording
from wamrt.api.session import open_session
from wamrt.config import ConfigError, ProcessConfig

DEFAULT_WAIT_S = 10.0
"""How long a replay waits for a subscriber before it starts anyway, s."""
LIVELINESS_TIMEOUT_S = 1.0
JSON_KIND = "json"
CYCLES_KIND = "cycles"


def parse_rate(value: str | float) -> float:
    """The replay speed factor: a finite number > 0 (ValueError with the reason otherwise)."""
    try:
        rate = float(value)
    except ValueError:
        raise ValueError(f"--rate: not a number: {value!r}") from None
    if not math.isfinite(rate) or rate <= 0.0:
        raise ValueError(f"--rate: must be a finite number > 0, got {value!r}")
    return rate


def parse_wait(value: str | float) -> float:
    """Seconds to wait for a subscriber: a finite number >= 0."""
    try:
        wait = float(value)
    except ValueError:
        raise ValueError(f"--wait: not a number: {value!r}") from None
    if not math.isfinite(wait) or wait < 0.0:
        raise ValueError(f"--wait: must be a finite number >= 0, got {value!r}")
    return wait


@dataclass
class Recording:
    """What a replay of ``path`` sends: its topics and how (``json`` | ``cycles``), the topics it leaves
    out and why, the recorded messages on its topics (``sim/cycles``: rows) and their time span, and
    whether the file was cut off (no summary: the recorder was killed)."""

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    left_out: dict[str, str] = field(default_factory=dict)
    messages: int = 0
    duration_s: float = 0.0
    truncated: bool = False

    @property
    def arms(self) -> list[str]:
        return sorted({t.split("/")[1] for t in self.topics if t.startswith("wam/") and t.count("/") >= 2})


def _kind(topic: str, message_encoding: str, schema_name: str | None) -> tuple[str | None, str]:
    """(kind, reason it is left out)."""
    import zenoh

    if recording.is_rpc_key(topic):
        return None, "an RPC key (requests are not replayed)"
    try:
        zenoh.KeyExpr(topic)
    except Exception:
        return None, "not a Zenoh key expression"
    if message_encoding != recording.JSON:
        return None, f"message encoding {message_encoding!r} (only json is replayed)"
    return (CYCLES_KIND if schema_name == recording.CYCLES_SCHEMA else JSON_KIND), ""


def _reader(f: IO[bytes], path: Path) -> Any:
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    try:
        return make_reader(f)
    except (McapError, OSError, ValueError, EOFError, struct.error) as e:
        raise ValueError(f"{path}: not an MCAP file ({e})") from None


def open_recording(path: str | Path) -> Recording:
    """Check ``path`` and list what a replay sends. ValueError (one line) for a missing file, a file that is
    not MCAP, or a recording with nothing to replay."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    p = Path(path)
    if not p.exists():
        raise ValueError(f"{p}: no such file")
    if not p.is_file():
        raise ValueError(f"{p}: not a file")
    rec = Recording(p)
    channels: list[tuple[str, str, str | None, int | None]] = []
    """(topic, message encoding, schema name, messages: None when the file does not say)."""
    try:
        with p.open("rb") as f:
            reader = _reader(f, p)
            try:
                summary = reader.get_summary()
            except (McapError, OSError, ValueError, EOFError, struct.error):
                summary = None
            if summary is not None:
                stats = summary.statistics
                for ch in summary.channels.values():
                    schema = summary.schemas.get(ch.schema_id)
                    n = stats.channel_message_counts.get(ch.id, 0) if stats is not None else None
                    channels.append((ch.topic, ch.message_encoding, schema.name if schema else None, n))
                if stats is not None:
                    rec.duration_s = max(0, stats.message_end_time - stats.message_start_time) / 1e9
            else:
                rec.truncated = True
                f.seek(0)
                seen: dict[str, list[Any]] = {}
                t_min = t_max = None
                with contextlib.suppress(McapError, OSError, ValueError, EOFError, struct.error):
                    for schema, ch, msg in NonSeekingReader(f).iter_messages(log_time_order=False):
                        entry = seen.setdefault(
                            ch.topic, [ch.message_encoding, schema.name if schema else None, 0]
                        )
                        entry[2] += 1
                        t_min = msg.log_time if t_min is None else min(t_min, msg.log_time)
                        t_max = msg.log_time if t_max is None else max(t_max, msg.log_time)
                channels = [(t, enc, name, n) for t, (enc, name, n) in seen.items()]
                if t_min is not None and t_max is not None:
                    rec.duration_s = (t_max - t_min) / 1e9
    except OSError as e:
        raise ValueError(f"{p}: cannot read: {e.strerror or e}") from None
    for topic, enc, name, n in channels:
        if n == 0:
            continue
        kind, why = _kind(topic, enc, name)
        if kind is None:
            rec.left_out[topic] = why
        else:
            rec.topics[topic] = kind
            rec.messages += n or 0
    if not rec.topics:
        raise ValueError(f"{p}: nothing to replay (no telemetry message in the recording)")
    return rec


def publications(rec: Recording) -> Iterator[tuple[int, str, bytes]]:
    """(log time ns, key, payload) of every message a replay sends, in log-time order (a truncated file
    in the order written); ``sim/cycles`` rows become their binary batches. ValueError on a corrupt
    recording."""
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    pending: dict[str, tuple[int, int, list[tuple[float, ...]]]] = {}
    """cycles topic -> (sequence, log time of its latest row, rows) of the batch being gathered."""

    def flush(topic: str) -> tuple[int, str, bytes]:
        _, t_ns, rows = pending.pop(topic)
        return t_ns, topic, recording.batch_payload(rows)

    with rec.path.open("rb") as f:
        if rec.truncated:
            messages = NonSeekingReader(f).iter_messages(topics=list(rec.topics), log_time_order=False)
        else:
            messages = _reader(f, rec.path).iter_messages(topics=list(rec.topics), log_time_order=True)
        try:
            for _, ch, msg in messages:
                topic = ch.topic
                if rec.topics[topic] != CYCLES_KIND:
                    yield msg.log_time, topic, msg.data
                    continue
                row = recording.row_from_message(msg.data)
                p = pending.get(topic)
                if p is not None and p[0] != msg.sequence:
                    yield flush(topic)
                    p = None
                if p is None:
                    pending[topic] = (msg.sequence, msg.log_time, [row])
                else:
                    p[2].append(row)
                    pending[topic] = (p[0], max(p[1], msg.log_time), p[2])
        except (McapError, EOFError, struct.error) as e:
            if not rec.truncated:
                raise ValueError(f"{rec.path}: corrupt recording ({e})") from None
            # a cut-off file ends mid-record: what came before it is replayed
        for topic in list(pending):
            yield flush(topic)


class _LiveGuard:
    """Watches the liveliness tokens of the recorded arms (history included): ``check`` raises once a
    daemon or emulator of one of them is alive."""

    def __init__(self, session: Any, arms: list[str]) -> None:
        self.live: str | None = None
        self._subs = [
            session.liveliness().declare_subscriber(f"wam/{arm}/**", self._on, history=True) for arm in arms
        ]
        # The subscriber's history arrives asynchronously; a get answers for the tokens already there.
        for arm in arms:
            for r in session.liveliness().get(f"wam/{arm}/**", timeout=LIVELINESS_TIMEOUT_S):
                if r.ok is not None:
                    self.live = str(r.ok.key_expr)

    def _on(self, sample: Any) -> None:
        import zenoh

        if sample.kind == zenoh.SampleKind.PUT:
            self.live = str(sample.key_expr)

    def check(self) -> None:
        if self.live is not None:
            raise ConfigError(
                f"{self.live} is alive: a daemon or emulator of this arm is on the Zenoh network, and a "
                "replay would mix recorded and live telemetry on the same keys (stop it, or replay with "
                "another [zenoh] listen)"
            )

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()


def _open(cfg: ProcessConfig) -> Any:
    try:
        return open_session(cfg, "replay")
    except ConfigError as e:
        listen = ", ".join(cfg.zenoh.listen)
        raise ConfigError(
            f"cannot take the daemon's place on {listen} (is a daemon or another replay running?): {e}"
        ) from None


def replay(
    cfg: ProcessConfig,
    path: str | Path,
    rate: str | float = 1.0,
    loop: bool = False,
    wait_s: str | float = DEFAULT_WAIT_S,
    stop: threading.Event | None = None,
    session: Any = None,
    say: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Republish ``path`` (``rate``: speed factor; ``loop``: again from the start until ``stop``).
    ``say``: progress lines. Returns ``{"path", "messages", "passes", "wall_s", "topics", "left_out"}``.
    Bad input (ValueError, ConfigError) is refused before anything is published; a live daemon or emulator
    of a recorded arm (ConfigError) also stops a replay under way."""
    import zenoh

    rate_f = parse_rate(rate)
    wait_f = parse_wait(wait_s)
    rec = open_recording(path)
    stop = stop or threading.Event()
    tell = say or (lambda _: None)
    own = session is None
    session = session if session is not None else _open(cfg)
    guard = None
    pubs: dict[str, Any] = {}
    sent = passes = 0
    t_start = time.monotonic()
    try:
        guard = _LiveGuard(session, rec.arms)
        for topic, kind in rec.topics.items():
            enc = (
                zenoh.Encoding.APPLICATION_JSON
                if kind == JSON_KIND
                else zenoh.Encoding.APPLICATION_OCTET_STREAM
            )
            pubs[topic] = session.declare_publisher(
                topic, encoding=enc, congestion_control=zenoh.CongestionControl.BLOCK
            )
        if wait_f > 0 and not _matched(pubs):
            tell(f"waiting up to {wait_f:g} s for a subscriber of {', '.join(sorted(pubs))}")
            t_end = time.monotonic() + wait_f
            while not _matched(pubs) and time.monotonic() < t_end and not stop.wait(0.02):
                guard.check()
        guard.check()
        t_start = time.monotonic()
        while not stop.is_set():
            n = _play(rec, pubs, rate_f, stop, guard)
            sent += n
            passes += 1
            if not loop or n == 0:
                break
    finally:
        for p in pubs.values():
            with contextlib.suppress(Exception):
                p.undeclare()
        if guard is not None:
            guard.close()
        if own:
            session.close()
    return {
        "path": str(rec.path),
        "messages": sent,
        "passes": passes,
        "wall_s": time.monotonic() - t_start,
        "topics": sorted(rec.topics),
        "left_out": dict(rec.left_out),
    }


def _matched(pubs: dict[str, Any]) -> bool:
    return any(p.matching_status.matching for p in pubs.values())


def _play(rec: Recording, pubs: dict[str, Any], rate: float, stop: threading.Event, guard: _LiveGuard) -> int:
    """One pass; returns the messages sent."""
    n = 0
    t0_log: int | None = None
    t0 = time.monotonic()
    for t_ns, topic, payload in publications(rec):
        if t0_log is None:
            t0_log = t_ns
        delay = t0 + (t_ns - t0_log) / 1e9 / rate - time.monotonic()
        if (delay > 0 and stop.wait(delay)) or stop.is_set():
            break
        guard.check()
        pubs[topic].put(payload)
        n += 1
    return n
