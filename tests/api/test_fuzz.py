"""Property-based fuzzing of every RPC against one running daemon and emulator (over Zenoh).

Whatever arrives (non-JSON, NaN, infinities, zero/negative/huge masses, wrong shapes and types, unknown
fields, missing or wrong token), the answer is a ``reply_err`` with a reason, nothing changes, and the
daemon keeps running. Requests that would be valid with the right token are sent with a wrong one.
"""

from __future__ import annotations

import json
import math
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.api.conftest import validator
from wamrt.api.client import Client
from wamrt.control.impedance_tuning import validate_request
from wamrt.impedance_rules import ImpedanceBounds, ImpedanceRuleError
from wamrt.rt.daemon import RequestRejectedError  # noqa: F401  (the daemon's reason type)

FUZZ = settings(
    max_examples=400,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    database=None,
)
ERR = validator("rpc_error")

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, -1.0, -1e-9, 0.05, 1e308, -1e308, 1e9, 5000.0001, 50.0001]),
    st.integers(min_value=-(10**30), max_value=10**30),
    st.just(10**400),
)
json_scalars = st.one_of(st.none(), st.booleans(), numbers, st.text(max_size=12))
json_values = st.one_of(
    json_scalars,
    st.lists(json_scalars, max_size=4),
    st.lists(st.lists(json_scalars, max_size=3), max_size=3),
    st.dictionaries(st.text(max_size=6), json_scalars, max_size=3),
)
matrices = st.one_of(
    st.lists(numbers, min_size=0, max_size=6),
    st.lists(st.lists(numbers, min_size=0, max_size=3), min_size=0, max_size=3),
    json_values,
)


def _tokens(good: str) -> st.SearchStrategy[Any]:
    return st.one_of(
        st.just(good),
        st.just(None),
        st.text(max_size=70),
        st.just(good[:-1]),
        st.just(good + "0"),
        json_values,
    )


def _encode(req: dict[str, Any], draw_raw: bool) -> bytes:
    text = json.dumps(req, allow_nan=True, default=str)
    return text.encode()


@pytest.fixture(scope="module")
def state0(client_a: Client) -> dict[str, Any]:
    _, st0 = client_a.call("get")
    return st0


def _state(client: Client) -> tuple[Any, ...]:
    _, s = client.call("get")
    return s["controller"], json.dumps(s["impedance"]["target"], sort_keys=True)


def _would_apply_impedance(req: dict[str, Any], status: dict[str, Any]) -> bool:
    """True if the daemon would accept these impedance fields (so the test must not send a good token)."""
    from wamrt.control.impedance import ImpedanceParams

    t = status["impedance"]["target"]
    cur = ImpedanceParams(*(tuple(v for row in t[n] for v in row) for n in ("M_d", "B_d", "K_d")))  # type: ignore[arg-type]
    b = status["impedance_bounds"]
    bounds = ImpedanceBounds(b["M_d"][0], b["M_d"][1], b["B_d"][1], b["K_d"][1])
    fields = {k: v for k, v in req.items() if k != "token"}
    if set(fields) - {"M_d", "B_d", "K_d"}:
        return False
    try:
        validate_request(fields, cur, bounds)
    except (ImpedanceRuleError, OverflowError, TypeError, ValueError):
        return False
    return True


BATCH = 4
"""Requests per example, sent concurrently (each one a fuzz case: 5000 cases in all)."""
SENT = {"n": 0}


def _check_rejected(client: Client, items: list[tuple[str, bytes | None]]) -> None:
    """Send every request at once, then check each got a reply_err with a reason."""
    pending = [(k, p, client.session.get(k, payload=p, timeout=10.0)) for k, p in items]
    for key, payload, handler in pending:
        replies = list(handler)
        assert replies, (key, payload)
        r = replies[0]
        assert r.ok is None, (key, payload[:200] if payload else payload, r.ok.payload.to_string())
        body = json.loads(r.err.payload.to_bytes())
        ERR.validate(body)
        SENT["n"] += 1


@FUZZ
@given(data=st.data())
def test_fuzz_set_impedance(client_a: Client, state0: dict[str, Any], data: st.DataObject) -> None:
    good = client_a.token
    assert good is not None
    items = []
    for _ in range(BATCH):
        items.append((client_a.keys.rpc("set_impedance"), _impedance_case(good, state0, data)))
    _check_rejected(client_a, items)


def _impedance_case(good: str, state0: dict[str, Any], data: st.DataObject) -> bytes:
    req: dict[str, Any] = data.draw(
        st.dictionaries(st.sampled_from(["M_d", "B_d", "K_d"]), matrices, max_size=3), label="fields"
    )
    if data.draw(st.booleans(), label="unknown field"):
        req[
            data.draw(
                st.text(min_size=1, max_size=8).filter(lambda k: k not in ("M_d", "B_d", "K_d", "token"))
            )
        ] = data.draw(json_values)
    tok = data.draw(_tokens(good), label="token")
    if tok is not None:
        req["token"] = tok
    if tok == good and _would_apply_impedance(req, state0):
        req["token"] = good + "x"
    return _encode(req, False)


@settings(FUZZ, max_examples=250)
@given(data=st.data())
def test_fuzz_set_controller(client_a: Client, data: st.DataObject) -> None:
    good = client_a.token
    assert good is not None
    key = client_a.keys.rpc("set_controller")
    _check_rejected(client_a, [(key, _controller_case(good, data)) for _ in range(BATCH)])


def _controller_case(good: str, data: st.DataObject) -> bytes:
    req: dict[str, Any] = {}
    if data.draw(st.booleans()):
        req["controller"] = data.draw(
            st.one_of(
                json_values, st.sampled_from(["smc", "id", "position", "gravity", "idle", "SMC", "smc "])
            )
        )
    if data.draw(st.booleans()):
        req[data.draw(st.text(max_size=8))] = data.draw(json_values)
    tok = data.draw(_tokens(good))
    if tok is not None:
        req["token"] = tok
    valid = (
        set(req) == {"controller", "token"}
        and req.get("controller") in ("smc", "id", "position", "gravity", "idle")
        and req.get("token") == good
    )
    if valid:
        req["token"] = "wrong"
    return _encode(req, False)


@settings(FUZZ, max_examples=250)
@given(data=st.data())
def test_fuzz_reset_fault_and_pendant(client_a: Client, data: st.DataObject) -> None:
    good = client_a.token
    assert good is not None
    _check_rejected(client_a, [_reset_or_pendant_case(client_a, good, data) for _ in range(BATCH)])


def _reset_or_pendant_case(client_a: Client, good: str, data: st.DataObject) -> tuple[str, bytes]:
    which = data.draw(st.sampled_from(["reset_fault", "pendant"]))
    req: dict[str, Any] = data.draw(st.dictionaries(st.text(max_size=8), json_values, max_size=3))
    if which == "pendant" and data.draw(st.booleans()):
        req["button"] = data.draw(
            st.one_of(json_values, st.sampled_from(["activate", "idle", "estop", "release"]))
        )
    tok = data.draw(_tokens(good))
    if tok is not None:
        req["token"] = tok
    allowed = {"token"} | ({"button"} if which == "pendant" else set())
    valid = req.get("token") == good and set(req) <= allowed
    if which == "pendant":
        valid = valid and req.get("button") in ("activate", "idle", "estop", "release")
    if valid:
        req["token"] = good[::-1]
    key = client_a.keys.pendant if which == "pendant" else client_a.keys.rpc("reset_fault")
    return key, _encode(req, False)


RAW = st.one_of(
    st.binary(min_size=1, max_size=64),
    st.text(min_size=1, max_size=40).map(str.encode),
    json_values.filter(lambda v: not isinstance(v, dict)).map(lambda v: json.dumps(v, default=str).encode()),
    st.sampled_from([b"NaN", b'{"K_d": [NaN, 1]}', b'{"M_d": [Infinity, 1]}', b"{" * 50, b"\x00", b"null"]),
)
RPCS = st.sampled_from(["get", "set_controller", "set_impedance", "reset_fault", "pendant"])


@settings(FUZZ, max_examples=350)
@given(cases=st.lists(st.tuples(RPCS, RAW), min_size=BATCH, max_size=BATCH))
def test_fuzz_raw_payloads(client_a: Client, cases: list[tuple[str, bytes]]) -> None:
    items: list[tuple[str, bytes | None]] = []
    for rpc, payload in cases:
        key = client_a.keys.pendant if rpc == "pendant" else client_a.keys.rpc(rpc)
        if rpc == "get":
            try:
                v = json.loads(payload)
                if isinstance(v, dict) and set(v) <= {"token"}:
                    continue  # a valid read
            except ValueError:
                pass
        items.append((key, payload))
    _check_rejected(client_a, items)


def test_after_fuzzing_nothing_changed_and_the_daemon_runs(client_a: Client, state0: dict[str, Any]) -> None:
    assert SENT["n"] >= 4900, SENT  # the raw-payload test skips the few valid reads it draws
    _, now = client_a.call("get")
    assert now["controller"] == state0["controller"]
    assert now["impedance"]["target"] == state0["impedance"]["target"]
    assert now["cycle"] > state0["cycle"]
    assert not any(math.isnan(v) for row in now["impedance"]["target"]["K_d"] for v in row)
