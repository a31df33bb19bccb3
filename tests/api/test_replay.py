"""``wamrt record``'s MCAP layout and ``wamrt replay``, against a telemetry source of known payloads on a
private Zenoh port: every channel JSON with a jsonschema schema, ``sim/cycles`` as rows, the metadata, RPC
and non-JSON keys left out; a replay into a real subscriber (same payloads, order, pace; loop; refused
while the arm is alive); bad input refused with one line."""

from __future__ import annotations

import datetime
import importlib.metadata
import itertools
import json
import shlex
import socket
import subprocess
import sys
import threading
import time
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jsonschema
import pytest
from mcap_reader import read_mcap

from tests.api.test_recording import FakeTruth, fake_truth
from wamrt.api import payloads
from wamrt.api.record import record
from wamrt.api.replay import replay
from wamrt.api.session import open_session
from wamrt.config import ConfigError, ProcessConfig, ZenohSettings
from wamrt.ports import free_tcp_port

REPO = Path(__file__).resolve().parents[2]
ARM = "wam0"
STATE, EVENTS, NOTES = f"wam/{ARM}/state", f"wam/{ARM}/events", f"wam/{ARM}/notes"
CYCLES, BLOB, RPC = f"wam/{ARM}/sim/cycles", f"wam/{ARM}/blob", f"wam/{ARM}/rpc/set_controller"
STATUS = {"ok": True, "mode": "idle", "controller": "gravity", "arm": ARM}
N_STATE = 60
STATE_EVERY_S = 0.025
ROWS_PER_BATCH = 5
ROW_SPACING_S = 0.005


@dataclass
class Source:
    """What the source published: (key, payload) in order, per key, the truths of each batch."""

    sent: list[tuple[str, bytes]] = field(default_factory=list)
    batches: list[list[tuple[float, FakeTruth]]] = field(default_factory=list)

    def of(self, key: str) -> list[bytes]:
        return [p for k, p in self.sent if k == key]


@dataclass
class Recorded:
    path: Path
    source: Source
    result: dict[str, Any]
    cfg: ProcessConfig
    argv: list[str]
    t_before: datetime.datetime
    t_after: datetime.datetime


def _cfg(port: int, connect: tuple[str, ...] = ()) -> ProcessConfig:
    return ProcessConfig(zenoh=ZenohSettings(arm=ARM, listen=(f"tcp/127.0.0.1:{port}",), connect=connect))


def _publish(session: Any, src: Source) -> None:
    """States every 25 ms for 1.5 s, a sim/cycles batch every 4th, two events, a JSON and a binary message
    on keys without a schema, and an RPC put."""
    import zenoh

    json_enc = zenoh.Encoding.APPLICATION_JSON
    pubs = {k: session.declare_publisher(k, encoding=json_enc) for k in (STATE, EVENTS, NOTES, BLOB)}
    pubs[CYCLES] = session.declare_publisher(CYCLES, encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM)
    t_end = time.monotonic() + 30
    while not pubs[STATE].matching_status.matching:  # the recorder's subscriber is there
        assert time.monotonic() < t_end, "the recorder never subscribed"
        time.sleep(0.01)

    def put(key: str, data: bytes) -> None:
        pubs[key].put(data)
        src.sent.append((key, data))

    k = 0
    next_t = time.monotonic()
    for i in range(N_STATE):
        put(STATE, payloads.dumps({"seq": i + 1, "t": next_t, "f_hat": [i / 7.0, None]}))
        if i % 4 == 3:
            now = time.monotonic()
            batch = []
            for j in range(ROWS_PER_BATCH):
                batch.append((now - (ROWS_PER_BATCH - 1 - j) * ROW_SPACING_S, fake_truth(k)))
                k += 1
            src.batches.append(batch)
            put(CYCLES, payloads.cycles_payload(batch))
        if i in (10, 30):
            put(EVENTS, payloads.dumps({"t": next_t, "kind": "mode", "detail": {"i": i}}))
        if i == 20:
            put(NOTES, b'{"note": "hello"}')
        if i == 25:
            put(BLOB, b"\x00\x01 not json")
        if i == 15:
            session.put(RPC, b'{"controller": "idle"}')  # not telemetry: neither recorded nor replayed
        next_t += STATE_EVERY_S
        time.sleep(max(0.0, next_t - time.monotonic()))


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Recorded]:
    tmp = tmp_path_factory.mktemp("rec")
    cfg = _cfg(free_tcp_port())
    out = tmp / "run.mcap"
    argv = ["wamrt", "record", "--out", str(out), "--note", "a b"]
    src_session = open_session(cfg, "daemon")  # the daemon's place: the recorder connects to it
    answered = threading.Event()

    def on_get(query: Any) -> None:
        query.reply(f"wam/{ARM}/rpc/get", json.dumps(STATUS).encode())  # its own key, as RpcServer
        answered.set()

    qbl = src_session.declare_queryable(f"wam/{ARM}/rpc/get", on_get)
    stop = threading.Event()
    result: dict[str, Any] = {}
    t_before = datetime.datetime.now(datetime.UTC)

    def run() -> None:
        result.update(record(cfg, out, stop=stop, argv=argv))

    th = threading.Thread(target=run)
    th.start()
    src = Source()
    try:
        _publish(src_session, src)
        assert answered.wait(10), "the recorder did not ask for the daemon's status"
        time.sleep(0.5)  # the last samples reach the recorder's queue
    finally:
        stop.set()
        th.join(timeout=30)
        qbl.undeclare()
        src_session.close()
    t_after = datetime.datetime.now(datetime.UTC)
    assert not th.is_alive() and result, "the recorder did not finish"
    yield Recorded(out, src, result, cfg, argv, t_before, t_after)


def _summary(path: Path) -> Any:
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return make_reader(f).get_summary()


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    """(topic, log time, sequence, data) in log-time order."""
    from mcap.reader import make_reader

    with path.open("rb") as f:
        return [(c.topic, m.log_time, m.sequence, m.data) for _, c, m in make_reader(f).iter_messages()]


# -- the recording ---------------------------------------------------------------------------------------


def test_every_channel_is_json_with_a_jsonschema_schema(recorded: Recorded) -> None:
    summary = _summary(recorded.path)
    assert summary is not None and summary.statistics is not None
    names = {}
    for ch in summary.channels.values():
        assert ch.message_encoding == "json", ch
        assert ch.schema_id != 0, f"{ch.topic} has no schema"
        schema = summary.schemas[ch.schema_id]
        assert schema.encoding == "jsonschema"
        doc = json.loads(schema.data)
        jsonschema.validators.validator_for(doc).check_schema(doc)
        names[ch.topic] = schema.name
    assert names == {STATE: "state", EVENTS: "events", NOTES: "any_json", CYCLES: "sim_cycles"}
    # each schema once, each channel once
    assert len(summary.schemas) == len(set(names.values())) and len(summary.channels) == len(names)
    # every message decodes and, but for the fake state (a few fields only), matches its channel's schema
    for topic, schema_name, data in read_mcap(recorded.path):
        msg = json.loads(data)
        if topic != STATE:
            doc = json.loads(next(s.data for s in summary.schemas.values() if s.name == schema_name))
            jsonschema.validators.validator_for(doc)(doc).validate(msg)
    assert recorded.result["skipped"] == {RPC: 1, BLOB: 1}
    src = recorded.source
    assert recorded.result["messages"] == {
        STATE: N_STATE, EVENTS: 2, NOTES: 1, CYCLES: ROWS_PER_BATCH * len(src.batches),
    }  # fmt: skip


def test_sim_cycles_rows_are_the_published_truth_at_their_own_times(recorded: Recorded) -> None:
    rows = [(t, s, json.loads(d)) for topic, t, s, d in _messages(recorded.path) if topic == CYCLES]
    flat = [(b, tm, tr) for b, batch in enumerate(recorded.source.batches) for tm, tr in batch]
    assert len(rows) == len(flat)
    by_seq: dict[int, list[int]] = {}
    for (t_ns, seq, msg), (b, t_mono, tr) in zip(rows, flat, strict=True):
        assert msg == {
            "t_mono": t_mono, "t": tr.t, "q": list(tr.q), "qd": list(tr.qd), "x": list(tr.x),
            "xd": list(tr.xd), "f_contact": list(tr.f_contact), "penetration": tr.penetration,
        }  # fmt: skip
        by_seq.setdefault(seq, []).append(t_ns)
        assert seq == b  # the batch's number on the key
    for times in by_seq.values():  # rows spaced as their t_mono (5 ms), to the rounding of a ns
        gaps = [b - a for a, b in itertools.pairwise(times)]
        assert all(abs(g - ROW_SPACING_S * 1e9) <= 2 for g in gaps), gaps


def test_the_metadata_names_version_commit_command_host_and_configuration(recorded: Recorded) -> None:
    from mcap.reader import make_reader

    with recorded.path.open("rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert set(meta) == {"wamrt", "config", "daemon_status"}
    w = meta["wamrt"]
    assert w["version"] == importlib.metadata.version("wamrt")
    git = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True)
    assert w["commit"] == (git.stdout.strip() if git.returncode == 0 else "unknown")
    assert w["git_dirty"] in ("true", "false", "unknown")
    assert shlex.split(w["command"]) == recorded.argv
    assert w["hostname"] == socket.gethostname() and w["key"] == "wam/**"
    date = datetime.datetime.fromisoformat(w["date"])
    assert recorded.t_before.replace(microsecond=0) <= date <= recorded.t_after
    assert meta["config"]["format"] == "toml"
    table = tomllib.loads(meta["config"]["toml"])
    assert table["zenoh"]["listen"] == list(recorded.cfg.zenoh.listen) and table["zenoh"]["arm"] == ARM
    assert table["loop"]["rate_hz"] == recorded.cfg.loop.rate_hz
    assert {k: json.loads(v) for k, v in meta["daemon_status"].items()} == {f"wam/{ARM}/rpc/get": STATUS}


# -- the replay ------------------------------------------------------------------------------------------


@dataclass
class Received:
    lock: threading.Lock = field(default_factory=threading.Lock)
    items: list[tuple[float, str, bytes, str]] = field(default_factory=list)

    def on(self, s: Any) -> None:
        with self.lock:
            self.items.append((time.monotonic(), str(s.key_expr), s.payload.to_bytes(), str(s.encoding)))

    def snapshot(self) -> list[tuple[float, str, bytes, str]]:
        with self.lock:
            return list(self.items)


def _replay_into_subscriber(
    path: Path, rate: float, loop: bool = False, until: int | None = None
) -> tuple[list[tuple[float, str, bytes, str]], dict[str, Any]]:
    """Replay ``path`` on a fresh port to a subscriber of ``wam/**`` (declared first); with ``loop``,
    stop once ``until`` states arrived."""
    cfg = _cfg(free_tcp_port())
    got = Received()
    sub_session = open_session(cfg, "record")
    sub = sub_session.declare_subscriber("wam/**", got.on)
    stop = threading.Event()
    result: dict[str, Any] = {}
    error: list[BaseException] = []

    def run() -> None:
        try:
            result.update(replay(cfg, path, rate, loop=loop, wait_s=30, stop=stop))
        except BaseException as e:
            error.append(e)

    th = threading.Thread(target=run)
    th.start()
    try:
        t_end = time.monotonic() + 60
        while th.is_alive() and time.monotonic() < t_end:
            if until is not None and sum(k == STATE for _, k, _, _ in got.snapshot()) >= until:
                stop.set()
            th.join(timeout=0.05)
        time.sleep(0.3)  # the last messages in flight
    finally:
        stop.set()
        th.join(timeout=10)
        sub.undeclare()
        sub_session.close()
    assert not error, error
    assert result, "the replay did not finish"
    return got.snapshot(), result


@pytest.mark.parametrize("rate", [1.0, 4.0])
def test_replay_sends_the_recorded_payloads_in_order_at_the_recorded_pace(
    recorded: Recorded, rate: float
) -> None:
    items, result = _replay_into_subscriber(recorded.path, rate)
    src = recorded.source
    keys = {k for _, k, _, _ in items}
    assert keys == {STATE, EVENTS, NOTES, CYCLES}, keys  # no RPC key, no non-JSON key
    json_keys = (STATE, EVENTS, NOTES)
    # the JSON messages, byte for byte and in the order they were published (across keys too)
    assert [(k, p) for _, k, p, _ in items if k in json_keys] == [
        (k, p) for k, p in src.sent if k in json_keys
    ]
    # the sim/cycles batches: the very payloads the source published, binary again
    assert [p for _, k, p, _ in items if k == CYCLES] == src.of(CYCLES)
    assert {e for _, k, _, e in items if k == CYCLES} == {"application/octet-stream"}
    assert {e for _, k, _, e in items if k == STATE} == {"application/json"}
    assert result["messages"] == len(items) and result["passes"] == 1
    # pace: the states' log times scaled by 1/rate; never early (but for the first one's latency), the
    # whole within a generous factor (a loaded machine only delays) that still tells x4 from x1
    logs = [t for topic, t, _, _ in _messages(recorded.path) if topic == STATE]
    recv = [t for t, k, _, _ in items if k == STATE]
    due = [(t - logs[0]) / 1e9 / rate for t in logs]
    for r, d in zip(recv, due, strict=True):
        assert r - recv[0] >= d - 0.1, (r - recv[0], d)
    span = recv[-1] - recv[0]
    assert due[-1] * 0.8 <= span <= due[-1] * 2.0 + 0.15, (span, due[-1])


def test_replay_loops_until_stopped(recorded: Recorded) -> None:
    items, result = _replay_into_subscriber(recorded.path, 4.0, loop=True, until=2 * N_STATE + 1)
    states = [p for _, k, p, _ in items if k == STATE]
    assert result["passes"] >= 2
    assert states[: 2 * N_STATE + 1] == (recorded.source.of(STATE) * 3)[: 2 * N_STATE + 1]


def test_replay_refuses_while_a_recorded_arm_is_alive(recorded: Recorded) -> None:
    live_cfg = _cfg(free_tcp_port())
    live = open_session(live_cfg, "daemon")
    token = live.liveliness().declare_token(f"wam/{ARM}/alive")
    got = Received()
    sub = live.declare_subscriber("wam/**", got.on)
    try:
        cfg = _cfg(free_tcp_port(), connect=live_cfg.zenoh.listen)
        with pytest.raises(ConfigError, match=f"wam/{ARM}/alive is alive"):
            replay(cfg, recorded.path, 1.0, wait_s=0)
        time.sleep(0.3)
    finally:
        sub.undeclare()
        token.undeclare()
        live.close()
    assert got.snapshot() == []


def _run_replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "wamrt", "replay", *args], capture_output=True, text=True, timeout=60
    )


def _empty_mcap(path: Path) -> Path:
    from mcap.writer import Writer

    with path.open("wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    return path


@pytest.mark.parametrize(
    ("case", "extra", "reason"),
    [
        ("missing", (), "no such file"),
        ("text", (), "not an MCAP file"),
        ("empty", (), "nothing to replay"),
        ("good", ("--rate", "0"), "--rate: must be a finite number > 0"),
        ("good", ("--rate", "-2"), "--rate: must be a finite number > 0"),
        ("good", ("--rate", "nan"), "--rate: must be a finite number > 0"),
        ("good", ("--rate", "inf"), "--rate: must be a finite number > 0"),
        ("good", ("--rate", "fast"), "--rate: not a number"),
        ("good", ("--wait", "-1"), "--wait: must be a finite number >= 0"),
    ],
)
def test_bad_input_is_refused_with_one_line(
    recorded: Recorded, tmp_path: Path, case: str, extra: tuple[str, ...], reason: str
) -> None:
    files = {
        "missing": tmp_path / "nope.mcap",
        "text": tmp_path / "notes.mcap",
        "empty": _empty_mcap(tmp_path / "empty.mcap"),
        "good": recorded.path,
    }
    files["text"].write_text("not a recording\n")
    r = _run_replay(str(files[case]), *extra)
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("wamrt replay: ") and reason in lines[0], r.stderr
    assert r.stdout == ""  # refused before anything started
