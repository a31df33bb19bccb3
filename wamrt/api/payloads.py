"""JSON payloads of the Zenoh API: telemetry formatting and RPC request parsing (pure functions).

Every request is checked here before anything reaches the daemon: UTF-8 JSON object, no unknown fields,
the control token for state-changing calls, the right types, finite numbers. A failed check raises
:class:`RpcError` whose message is the reason sent back in ``{"ok": false, "error": reason}``.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Iterable, Mapping
from typing import Any

from wamrt.api.auth import check_token
from wamrt.impedance_rules import ImpedanceRuleError, as_matrix, json_type
from wamrt.wire.state import LAYOUT
from wamrt.wire.state import json_number as num
from wamrt.wire.state import observer_json as observer_json

MAX_REQUEST_BYTES = 64 * 1024
PENDANT_BUTTONS = ("activate", "idle", "estop", "release")
IMPEDANCE_FIELDS = ("M_d", "B_d", "K_d")


class RpcError(ValueError):
    """A rejected request; the message is the reason."""


# -- numbers ---------------------------------------------------------------------------------------------


def vec(v: Iterable[float]) -> list[float | None]:
    return [num(a) for a in v]


def dumps(obj: Any) -> bytes:
    """Strict JSON (no NaN tokens; non-finite numbers become null), UTF-8."""
    return json.dumps(_finite(obj), separators=(",", ":"), allow_nan=False, default=str).encode()


def _finite(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


# -- telemetry -------------------------------------------------------------------------------------------


def state_message(
    snap: Any,
    gains: Mapping[str, Iterable[float]],
    period_error_us_p99: float | None = None,
    telemetry_dropped: int = 0,
) -> dict[str, Any]:
    """``wam/<arm>/state`` as a dict (``wamrt.wire.state.LAYOUT.message``) from a daemon ``Snapshot``;
    ``gains``: the latest observer gains (the loop sends them only every tenth sample)."""
    return LAYOUT.message(
        snap, gains, period_error_us_p99=period_error_us_p99, telemetry_dropped=telemetry_dropped
    )


def truth_message(tr: Any) -> dict[str, Any]:
    """``wam/<arm>/sim/truth`` from an emulator ``Truth``."""
    return {
        "t": tr.t,
        "q": vec(tr.q),
        "qd": vec(tr.qd),
        "x": vec(tr.x),
        "f_contact": vec(tr.f_contact),
        "tau_applied": vec(tr.tau_applied),
    }


CYCLE_COLUMNS = (
    "t_mono", "t", "q_1", "q_2", "qd_1", "qd_2", "x_1", "x_2", "xd_1", "xd_2", "f_1", "f_2", "penetration",
)  # fmt: skip
"""Columns of a ``sim/cycles`` record: CLOCK_MONOTONIC time (s) of the GET P, emulator time (s), joint
angles (rad) and rates (rad/s), tool point (m) and velocity (m/s), contact force on the tool (N, world x-z),
penetration (m)."""
CYCLES_MAGIC = b"WCY1"
_CYCLE = struct.Struct("<" + "d" * len(CYCLE_COLUMNS))


def cycles_payload(batch: Iterable[tuple[float, Any]]) -> bytes:
    """``wam/<arm>/sim/cycles`` from (CLOCK_MONOTONIC s, emulator ``Truth``) records: ``CYCLES_MAGIC`` then
    one little-endian float64 row of ``CYCLE_COLUMNS`` per record. Binary, because the emulator packs it
    between the frames it answers in real time: a JSON batch held its interpreter lock for ~0.45 ms."""
    pack = _CYCLE.pack
    parts = [CYCLES_MAGIC]
    for t_mono, tr in batch:
        q, qd, x, xd, f = tr.q, tr.qd, tr.x, tr.xd, tr.f_contact
        parts.append(
            pack(t_mono, tr.t, q[0], q[1], qd[0], qd[1], x[0], x[1], xd[0], xd[1], f[0], f[1], tr.penetration)
        )
    return b"".join(parts)


def parse_cycles(payload: bytes) -> list[tuple[float, ...]]:
    """The rows of a ``cycles_payload`` (each a tuple in ``CYCLE_COLUMNS`` order). Raises ValueError on a
    payload of another kind or a truncated one."""
    if payload[:4] != CYCLES_MAGIC or (len(payload) - 4) % _CYCLE.size:
        raise ValueError(f"not a sim/cycles payload ({len(payload)} bytes)")
    return [row for row in _CYCLE.iter_unpack(payload[4:])]


# -- requests --------------------------------------------------------------------------------------------


def parse_request(
    payload: bytes | None, fields: Iterable[str], token: str | None, *, allow_empty: bool = False
) -> dict[str, Any]:
    """The request object. ``fields``: the allowed fields besides ``token``; ``token``: the control token
    the request must carry (None: a read, the token is optional and ignored)."""
    if not payload:
        if allow_empty:
            return {}
        raise RpcError("empty request: expected a JSON object" + (" with a token" if token else ""))
    if len(payload) > MAX_REQUEST_BYTES:
        raise RpcError(f"request too large ({len(payload)} bytes, at most {MAX_REQUEST_BYTES})")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError:
        raise RpcError("request is not UTF-8 text") from None
    try:
        req = json.loads(text, parse_constant=_reject_constant)
    except RpcError:
        raise
    except (ValueError, RecursionError) as e:
        raise RpcError(f"request is not valid JSON: {str(e)[:120]}") from None
    if not isinstance(req, dict):
        raise RpcError(f"request must be a JSON object, got {json_type(req)}")
    allowed = {*fields, "token"}
    unknown = [k for k in req if k not in allowed]
    if unknown:
        known = ", ".join(sorted(allowed))
        raise RpcError(f"unknown field(s): {', '.join(sorted(map(repr, unknown)))[:200]} (known: {known})")
    if token is not None:
        if "token" not in req:
            raise RpcError("missing token: state-changing requests need the control token (wamrt token)")
        if not isinstance(req["token"], str):
            raise RpcError(f"token must be a string, got {json_type(req['token'])}")
        if not check_token(token, req["token"]):
            raise RpcError("invalid token")
    req.pop("token", None)
    return req


def _reject_constant(name: str) -> Any:
    raise RpcError(f"request is not valid JSON: {name} is not a JSON number")


def controller_request(req: Mapping[str, Any]) -> str:
    if "controller" not in req:
        raise RpcError("missing field 'controller'")
    name = req["controller"]
    if not isinstance(name, str):
        raise RpcError(f"controller must be a string, got {json_type(name)}")
    return name


def impedance_request(req: Mapping[str, Any]) -> dict[str, Any]:
    """The matrices of a set_impedance request in their accepted forms (``wamrt.impedance_rules.as_matrix``:
    shape and numbers; the daemon checks the rest against its bounds), each as given: [x, z], 4 numbers or
    two rows."""
    if not any(k in req for k in IMPEDANCE_FIELDS):
        raise RpcError("nothing to set: give at least one of M_d, B_d, K_d")
    out: dict[str, Any] = {}
    for name in IMPEDANCE_FIELDS:
        if name not in req:
            continue
        v = req[name]
        try:
            as_matrix(name, v)
        except ImpedanceRuleError as e:
            raise RpcError(str(e)) from None
        out[name] = [[float(a) for a in r] for r in v] if isinstance(v[0], list) else [float(a) for a in v]
    return out


def pendant_request(req: Mapping[str, Any]) -> str:
    if "button" not in req:
        raise RpcError("missing field 'button'")
    b = req["button"]
    if not isinstance(b, str) or b not in PENDANT_BUTTONS:
        shown = repr(b)[:40] if isinstance(b, str) else json_type(b)
        raise RpcError(f"unknown button {shown} (buttons: {', '.join(PENDANT_BUTTONS)})")
    return b


def ok(result: Mapping[str, Any]) -> bytes:
    return dumps({"ok": True, **result})


def error(reason: str) -> bytes:
    return dumps({"ok": False, "error": reason})


def state_bytes(snap: Any, observer: str, p99: float | None, dropped: int) -> bytes:
    """``dumps(state_message(snap, gains, p99, dropped))`` in one %-format (``wamrt.wire.state``);
    ``observer``: ``observer_json(gains)``."""
    return LAYOUT.encode(snap, observer, p99, dropped)
