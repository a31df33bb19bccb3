"""The daemon and emulator as processes on a private Zenoh port: telemetry rate and seq accounting,
payloads against the schemas, the token, sockets, MCAP recording and its replay."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
from mcap_reader import read_mcap

from tests.api.conftest import Collector, validator
from wamrt.api.client import Client, query
from wamrt.bench.system import LocalSystem, ensure_active
from wamrt.bench.telemetry import StateCounter
from wamrt.protocol.bus import DEFAULT_UDP_GROUP


def test_state_arrives_at_the_configured_rate_with_every_seq_accounted(client_a: Client) -> None:
    counter = StateCounter()
    sub = client_a.session.declare_subscriber(
        client_a.keys.state, lambda s: counter.feed(s.payload.to_bytes())
    )
    try:
        time.sleep(1.0)
        counter.reset()
        _, before = client_a.call("get")
        time.sleep(5.0)
        _, after = client_a.call("get")
    finally:
        sub.undeclare()
    rep = counter.report(100.0)
    # Every seq in the window is either received or counted as a gap (dropped); none duplicated.
    assert rep["accounted"], rep
    assert rep["duplicates_or_reordered"] == 0, rep
    assert rep["messages"] >= 400, rep
    # Snapshots come every 5th executed cycle; cycles the loop skips on overruns (a loaded machine, not
    # the API) lower the production rate, so the rate is checked against what the loop produced as well.
    cycles = after["cycle"] - before["cycle"]
    produced_hz = cycles / 5 / 5.0
    assert abs(rep["rate_hz"] / produced_hz - 1.0) <= 0.05, (rep, produced_hz)
    assert rep["seq_missing"] <= 0.01 * rep["seq_span"], rep
    if produced_hz >= 95.0:
        assert abs(rep["rate_error"]) <= 0.05, rep


def test_publications_match_their_schemas(client_a: Client) -> None:
    col = Collector(client_a.session, "wam/wam0/**")
    try:
        time.sleep(1.5)
        ok, _ = client_a.call("set_controller", {"controller": "idle"})
        ok2, _ = client_a.call("set_controller", {"controller": "gravity"})
        assert ok and ok2
        col.wait_for(lambda m: m.get("kind") == "controller", timeout=10)
        time.sleep(0.3)
    finally:
        col.close()
    items = col.snapshot()
    by_key: dict[str, list[dict[str, object]]] = {}
    for _, k, m in items:
        by_key.setdefault(k, []).append(m)
    assert set(by_key) >= {"wam/wam0/state", "wam/wam0/sim/truth", "wam/wam0/events"}, set(by_key)
    for k, schema in (
        ("wam/wam0/state", "state"),
        ("wam/wam0/sim/truth", "sim_truth"),
        ("wam/wam0/events", "events"),
    ):
        v = validator(schema)
        for m in by_key[k]:
            v.validate(m)
    assert len(by_key["wam/wam0/sim/truth"]) >= 100
    assert all(m["observer"] for m in by_key["wam/wam0/state"])


def test_rpc_replies_match_their_schemas(client_a: Client) -> None:
    err = validator("rpc_error")
    ok, r = client_a.call("get")
    assert ok
    validator("rpc_get_reply").validate(r)
    ok, r = client_a.call("set_controller", {"controller": "gravity"})
    assert ok and r["controller"] == "gravity"
    validator("rpc_set_controller_reply").validate(r)
    target = r  # noqa: F841
    ok, r = client_a.call("set_impedance", {"K_d": [[250, 0], [0, 250]]})
    assert ok, r
    validator("rpc_set_impedance_reply").validate(r)
    assert r["target"]["K_d"] == [[250.0, 0.0], [0.0, 250.0]]
    ok, r = client_a.call("set_impedance", {"K_d": [200, 200]})
    assert ok
    ok, r = client_a.call("pendant", {"button": "idle"})
    assert ok, r
    validator("rpc_pendant_reply").validate(r)
    _, st = client_a.call("get")
    if st["mode"] == "fault":
        ok, r = client_a.call("reset_fault")
        assert ok, r
        validator("rpc_reset_fault_reply").validate(r)
    else:
        ok, r = client_a.call("reset_fault")
        assert not ok and "no fault" in r["error"]
        err.validate(r)
    for rpc in ("set_controller", "set_impedance", "reset_fault", "pendant"):
        ok, r = client_a.call(rpc, {"token": "wrong"})
        assert not ok
        err.validate(r)


def test_without_the_token_no_state_changing_call_succeeds(arm_a: LocalSystem, client_a: Client) -> None:
    _, before = client_a.call("get")
    s = client_a.session
    keys = client_a.keys
    requests = [
        (keys.rpc("set_controller"), {"controller": "idle"}),
        (keys.rpc("set_impedance"), {"K_d": [321, 321]}),
        (keys.rpc("reset_fault"), {}),
        (keys.pendant, {"button": "estop"}),
    ]
    for key, req in requests:
        for tok in (None, "", "0" * 64, client_a.token + "x", client_a.token.upper(), 42):  # type: ignore[operator]
            body = dict(req) if tok is None else {**req, "token": tok}
            ok, r = query(s, key, json.dumps(body).encode())
            assert not ok and r["ok"] is False and r["error"], (key, body, r)
            assert "token" in r["error"]
    _, after = client_a.call("get")
    assert after["controller"] == before["controller"]
    assert after["impedance"]["target"] == before["impedance"]["target"]
    assert after["mode"] == before["mode"] or before["mode"] == "fault" or after["mode"] == "fault"


def _sockets(pid: int) -> list[tuple[str, str, int, str]]:
    """(proto, local address, port, state) of every inet socket the process holds."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        with open(f"/proc/{pid}/net/{proto}") as f:
            next(f)
            for line in f:
                cols = line.split()
                if cols[9] not in inodes:
                    continue
                addr_hex, port_hex = cols[1].split(":")
                out.append((proto, _addr(addr_hex), int(port_hex, 16), cols[3]))
    return out


def _addr(h: str) -> str:
    import ipaddress

    b = bytes.fromhex(h)
    if len(b) == 4:
        return str(ipaddress.IPv4Address(b[::-1]))
    words = [b[i : i + 4][::-1] for i in range(0, 16, 4)]
    return str(ipaddress.IPv6Address(b"".join(words)))


def _loopback(a: str) -> bool:
    import ipaddress

    ip = ipaddress.ip_address(a)
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        ip = ip.ipv4_mapped
    return ip.is_loopback


def test_nothing_listens_beyond_loopback(arm_a: LocalSystem, client_a: Client) -> None:
    for kind, pid in arm_a.pids().items():
        socks = _sockets(pid)
        listening = [s for s in socks if s[0].startswith("tcp") and s[3] == "0A"]
        assert listening, (kind, socks)
        for proto, addr, port, _ in listening:
            assert _loopback(addr), f"{kind} listens on {proto} {addr}:{port}"
        if kind == "daemon":
            assert any(p == arm_a.zenoh_port for _, _, p, _ in listening)
        # UDP: no Zenoh scouting socket (7446); the CAN bus's udp_multicast socket is bound to its group
        # (joined on loopback only), never to a unicast address beyond loopback.
        for proto, addr, port, _ in (s for s in socks if s[0].startswith("udp")):
            assert port != 7446, f"{kind}: Zenoh multicast scouting socket"
            group = port == arm_a.bus_port and addr == DEFAULT_UDP_GROUP
            assert _loopback(addr) or group, f"{kind} has {proto} {addr}:{port}"


def test_liveliness_tokens(client_a: Client) -> None:
    alive = {str(r.ok.key_expr) for r in client_a.session.liveliness().get("wam/wam0/**", timeout=3) if r.ok}
    assert {"wam/wam0/alive", "wam/wam0/sim/alive"} <= alive


@pytest.fixture(scope="module")
def recording_a(arm_a: LocalSystem, client_a: Client, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """3 s of arm A's telemetry, recorded by ``wamrt record`` as a process."""
    out = tmp_path_factory.mktemp("record") / "run.mcap"
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "wamrt",
            "record",
            "--out",
            str(out),
            "--duration",
            "3",
            "--config",
            str(arm_a.config_path),
        ],
        capture_output=True,
        text=True,
        timeout=90,
    )
    assert r.returncode == 0, r.stderr
    assert "messages" in r.stdout
    return out


def test_record_writes_mcap_that_reads_back(recording_a: Path) -> None:
    from mcap.reader import make_reader

    msgs = read_mcap(recording_a)
    topics = {t for t, _, _ in msgs}
    assert {"wam/wam0/state", "wam/wam0/sim/truth", "wam/wam0/sim/cycles"} <= topics
    schemas = {
        "wam/wam0/state": "state",
        "wam/wam0/sim/truth": "sim_truth",
        "wam/wam0/events": "events",
        "wam/wam0/sim/cycles": "sim_cycles",
    }
    n = {t: 0 for t in schemas}
    for topic, schema, data in msgs:
        assert schema == schemas[topic], topic  # nothing else is published under wam/wam0/
        validator(schema).validate(json.loads(data))
        n[topic] += 1
    assert n["wam/wam0/state"] >= 150
    # one row per GET P: at 500 Hz, about 5 rows per state sample (100 Hz)
    assert n["wam/wam0/sim/cycles"] >= 3 * n["wam/wam0/state"], n
    with recording_a.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
    assert summary is not None
    assert all(c.schema_id != 0 and c.message_encoding == "json" for c in summary.channels.values())
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
    assert {"wamrt", "config", "daemon_status"} <= set(meta)
    assert "record" in meta["wamrt"]["command"] and meta["wamrt"]["version"]
    status = json.loads(meta["daemon_status"]["wam/wam0/rpc/get"])
    assert status["ok"] and status["arm"] == "wam0" and status["rate_hz"] == 500.0


def test_replay_of_a_recording_gives_a_subscriber_the_recorded_telemetry(recording_a: Path) -> None:
    """The dashboard's keys and sim/cycles, as recorded, to a subscriber of a replay on another port."""
    import threading

    from wamrt.api import payloads
    from wamrt.api.replay import replay
    from wamrt.api.session import open_session
    from wamrt.config import ProcessConfig, ZenohSettings
    from wamrt.ports import free_tcp_port

    cfg = ProcessConfig(zenoh=ZenohSettings(listen=(f"tcp/127.0.0.1:{free_tcp_port()}",)))
    got: list[tuple[str, bytes]] = []
    lock = threading.Lock()

    def on(s: Any) -> None:
        with lock:
            got.append((str(s.key_expr), s.payload.to_bytes()))

    session = open_session(cfg, "record")
    sub = session.declare_subscriber("wam/**", on)
    try:
        result = replay(cfg, recording_a, rate=2.0, wait_s=30)
        time.sleep(0.3)
    finally:
        sub.undeclare()
        session.close()
    recorded = read_mcap(recording_a)
    for key in ("wam/wam0/state", "wam/wam0/sim/truth", "wam/wam0/events"):
        assert [p for k, p in got if k == key] == [d for t, _, d in recorded if t == key], key
    rows = [r for k, p in got if k == "wam/wam0/sim/cycles" for r in payloads.parse_cycles(p)]
    want = [json.loads(d) for t, _, d in recorded if t == "wam/wam0/sim/cycles"]
    assert len(rows) == len(want) and [r[0] for r in rows] == [w["t_mono"] for w in want]
    assert result["messages"] == len(got)


def test_record_rejects_a_bad_out_name(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "wamrt", "record", "--out", str(tmp_path / "x.txt"), "--duration", "1"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2 and ".mcap" in r.stderr


def test_the_arm_activates_through_the_pendant(client_a: Client) -> None:
    st = ensure_active(client_a, timeout=45)
    assert st["mode"] == "active"
