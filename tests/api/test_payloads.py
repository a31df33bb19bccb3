"""In-process checks of the payload layer: request parsing, message formatting against the schemas,
session configuration, token creation."""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import stat

import pytest

from tests.api.conftest import validator
from wamrt.api import payloads
from wamrt.api.auth import read_or_create_token
from wamrt.api.payloads import RpcError, parse_request
from wamrt.api.schemas import schema_for_key, schema_names
from wamrt.api.session import session_config
from wamrt.config import ProcessConfig, ZenohSettings
from wamrt.control.impedance import ImpedanceParams
from wamrt.wire.state import Snapshot

TOK = "a" * 64


def test_every_schema_is_a_valid_schema() -> None:
    import jsonschema

    names = schema_names()
    for n in ("state", "events", "sim_truth", "rpc_error"):
        assert n in names
    for rpc in ("get", "set_controller", "set_impedance", "reset_fault", "pendant"):
        assert f"rpc_{rpc}_request" in names and f"rpc_{rpc}_reply" in names
    for n in names:
        v = validator(n)
        jsonschema.validators.validator_for(v.schema).check_schema(v.schema)
    assert schema_for_key("wam/x/state") == "state" and schema_for_key("wam/x/sim/truth") == "sim_truth"


def _snapshot(**kw: object) -> Snapshot:
    p = ImpedanceParams()
    base = dict(
        t=1.0, seq=7, mode="active", controller="smc", q=(0.1, 0.2), qd_hat=(0.0, 0.0), tau=(1.0, -1.0),
        x=(0.3, 0.4), x_d=(0.3, 0.4), xd_hat=(0.0, 0.0), f_hat=(0.0, float("nan")), i_e=(0.0, 0.0),
        s=(0.0, 0.0), gains={"L": [1.0, 2.0]}, imp_effective=p, imp_target=p, tank_j=float("nan"),
        period_error_us=3.0, compute_us=40.0, overruns=0, fault="", t_cycle=1.0, phase="paper",
        xd_d=(0.0, 0.1), xdd_d=(0.0, 0.0), stuck=(False, True), incomplete_cycles=0, late_cycles=0,
        t_irregular=-math.inf, dtau=(0.1, -0.1), payload_change_n=math.nan,
    )  # fmt: skip
    base.update(kw)
    return Snapshot(**base)  # type: ignore[arg-type]


def test_state_message_matches_the_schema_and_is_strict_json() -> None:
    msg = payloads.state_message(_snapshot(), {"L": [1.0, 2.0]}, 5.0, 0)
    raw = payloads.dumps(msg)
    decoded = json.loads(raw, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    validator("state").validate(decoded)
    assert decoded["f_hat"] == [0.0, None] and decoded["tank"] is None
    assert set(decoded) >= {"t", "seq", "controller", "mode", "q", "qd_hat", "tau", "x", "x_d", "xd_hat"}


def test_truth_message_matches_the_schema() -> None:
    from sim_backend.world import Truth

    tr = Truth(1.0, (0.0, 1.0), (0.0, 0.0), (0.5, 0.1), (0.0, 0.0), (3.0, 0.0), (1.0, 2.0), 0.0)
    validator("sim_truth").validate(json.loads(payloads.dumps(payloads.truth_message(tr))))


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (None, "empty request"),
        (b"", "empty request"),
        (b"\xff\xfe", "not UTF-8"),
        (b"{", "not valid JSON"),
        (b'{"K_d": [NaN, 1]}', "NaN is not a JSON number"),
        (b'{"K_d": [Infinity, 1]}', "Infinity is not a JSON number"),
        (b"[1, 2]", "must be a JSON object"),
        (b'"x"', "must be a JSON object"),
        (b'{"K_d": [1, 1], "bogus": 1}', "unknown field"),
        (b'{"K_d": [1, 1]}', "missing token"),
        (b'{"K_d": [1, 1], "token": 5}', "token must be a string"),
        (b'{"K_d": [1, 1], "token": "nope"}', "invalid token"),
        (b"[" * 100000, "too large"),
        (b"[" * 20000 + b"]" * 20000, "not valid JSON"),
    ],
)
def test_bad_requests_are_rejected_with_a_reason(payload: bytes | None, reason: str) -> None:
    with pytest.raises(RpcError, match=reason):
        parse_request(payload, ("M_d", "B_d", "K_d"), TOK)


@pytest.mark.parametrize(
    ("req", "reason"),
    [
        ({}, "nothing to set"),
        ({"K_d": "stiff"}, "expected"),
        ({"K_d": [1, 2, 3]}, "expected"),
        ({"K_d": [[1, 2], [3]]}, "two rows"),
        ({"K_d": [True, 1]}, "numbers"),
        ({"K_d": [10**400, 1]}, "huge integer"),
        ({"K_d": [1e308 * 10, 1]}, "finite"),
        ({"M_d": [math.nan, 1]}, "finite"),
    ],
)
def test_impedance_shapes(req: dict[str, object], reason: str) -> None:
    with pytest.raises(RpcError, match=reason):
        payloads.impedance_request(req)


def test_reads_need_no_token_and_ignore_one() -> None:
    assert parse_request(None, (), None, allow_empty=True) == {}
    assert parse_request(b'{"token": "x"}', (), None, allow_empty=True) == {}
    with pytest.raises(RpcError, match="unknown field"):
        parse_request(b'{"a": 1}', (), None, allow_empty=True)


def test_good_request_strips_the_token() -> None:
    req = parse_request(json.dumps({"K_d": [[300, 0], [0, 300]], "token": TOK}).encode(), ("K_d",), TOK)
    assert payloads.impedance_request(req) == {"K_d": [[300.0, 0.0], [0.0, 300.0]]}


def _insert_log(cfg: ProcessConfig, role: str) -> dict[str, str]:
    """The keys session_config sets (recorded through a fake zenoh.Config)."""
    import zenoh

    calls: dict[str, str] = {}

    class Fake:
        def insert_json5(self, k: str, v: str) -> None:
            calls[k] = v

    orig = zenoh.Config
    zenoh.Config = Fake  # type: ignore[misc,assignment]
    try:
        session_config(cfg, role)
    finally:
        zenoh.Config = orig  # type: ignore[misc]
    return calls


def test_default_sessions_stay_on_loopback_without_scouting() -> None:
    d = _insert_log(ProcessConfig(), "daemon")
    assert json.loads(d["listen/endpoints"]) == ["tcp/127.0.0.1:7447"]
    assert json.loads(d["connect/endpoints"]) == []
    assert d["scouting/multicast/enabled"] == "false" and d["mode"] == '"peer"'
    e = _insert_log(ProcessConfig(), "emulator")
    assert json.loads(e["listen/endpoints"]) == ["tcp/127.0.0.1:0"]
    assert json.loads(e["connect/endpoints"]) == ["tcp/127.0.0.1:7447"]


def test_remote_endpoints_credentials_and_tls_pass_through() -> None:
    z = ZenohSettings(
        mode="client", connect=("tls/robot.lan:7447",), username="op", password="pw", tls_root_ca="/ca.pem"
    )
    c = _insert_log(ProcessConfig(zenoh=z), "dashboard")
    assert "listen/endpoints" not in c
    assert json.loads(c["connect/endpoints"]) == ["tcp/127.0.0.1:7447", "tls/robot.lan:7447"]
    assert json.loads(c["transport/auth/usrpwd/user"]) == "op"
    assert json.loads(c["transport/auth/usrpwd/password"]) == "pw"
    assert json.loads(c["transport/link/tls/root_ca_certificate"]) == "/ca.pem"


def _make_token(path: str, q: multiprocessing.Queue) -> None:  # type: ignore[type-arg]
    q.put(read_or_create_token(path))


def test_token_creation_is_atomic_across_processes(tmp_path) -> None:  # type: ignore[no-untyped-def]
    path = str(tmp_path / "d" / "token")
    ctx = multiprocessing.get_context("spawn")
    q = ctx.Queue()
    procs = [ctx.Process(target=_make_token, args=(path, q)) for _ in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(30)
    tokens = {q.get(timeout=5) for _ in procs}
    assert len(tokens) == 1 and len(next(iter(tokens))) == 64
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert os.listdir(tmp_path / "d") == ["token"]


def test_fast_state_bytes_equal_the_reference_formatting() -> None:
    """``state_bytes`` (used by the publishers) is byte-for-byte ``dumps(state_message(...))``."""
    import random

    rnd = random.Random(6)
    odd = [0.0, -0.0, 1e-300, 1e300, math.nan, math.inf, -math.inf, 1, 3]

    def f() -> float:
        return rnd.choice(odd) if rnd.random() < 0.3 else rnd.uniform(-1e3, 1e3)

    def m() -> tuple[float, float, float, float]:
        return (f(), f(), f(), f())

    for i in range(500):
        vecs = {k: (f(), f()) for k in ("q", "qd_hat", "tau", "x", "x_d", "xd_hat", "f_hat", "i_e", "s")}
        snap = _snapshot(
            t=rnd.choice([1.0, 123.456, math.nan, 5]), seq=i + 1, mode=rnd.choice(["active", "idle"]),
            fault=rnd.choice(["", 'é"\\\n x', "estop"]), imp_effective=ImpedanceParams(m(), m(), m()),
            tank_j=f(), period_error_us=f(), compute_us=f(), overruns=rnd.randint(0, 10**12), **vecs,
        )  # fmt: skip
        gains = {"L": [f(), f()], "gé": [f()]}
        p99 = rnd.choice([None, f()])
        ref = payloads.dumps(payloads.state_message(snap, gains, p99, i))
        assert payloads.state_bytes(snap, payloads.observer_json(gains), p99, i) == ref
