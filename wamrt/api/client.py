"""The client side of the wamrt Zenoh API: :func:`query` is the one RPC call (scripts, tests, the
dashboard and ``wamrt demo`` all go through it), :class:`Client` adds the arm's keys and the token.

from wamrt.api.client import Client
with Client(cfg) as c:
    print(c.call("get"))
    c.call("set_impedance", {"K_d": [300, 300]})   # the token is added from [auth] token_file
"""

from __future__ import annotations

import json
from typing import Any

from wamrt.api.auth import read_token
from wamrt.api.session import arm_keys, open_session
from wamrt.config import ProcessConfig


class RpcFailedError(RuntimeError):
    """No reply (timeout, no queryable) or an unreadable one."""


def query(session: Any, key: str, payload: bytes | None, timeout: float = 5.0) -> tuple[bool, dict[str, Any]]:
    """One query: (ok, reply object); ``ok`` is False for a ``reply_err`` (whose text, when not a JSON
    object, becomes ``{"error": text}``). RpcFailedError: no reply, or an ok reply that is not an object."""
    replies = list(session.get(key, payload=payload, timeout=timeout))
    for r in replies:
        sample = r.ok
        if sample is not None:
            return True, _obj(sample.payload.to_bytes())
        err = r.err
        if err is not None:
            try:
                return False, _obj(err.payload.to_bytes())
            except RpcFailedError:
                return False, {"error": err.payload.to_bytes().decode("utf-8", "replace")}
    raise RpcFailedError(f"{key}: no reply within {timeout} s (is the daemon running?)")


def _obj(b: bytes) -> dict[str, Any]:
    try:
        v = json.loads(b)
    except ValueError as e:
        raise RpcFailedError(f"reply is not JSON: {b[:80]!r}") from e
    if not isinstance(v, dict):
        raise RpcFailedError(f"reply is not a JSON object: {b[:80]!r}")
    return v


class Client:
    """A client session for one arm; ``call`` adds the token (if readable) to state-changing requests."""

    def __init__(self, cfg: ProcessConfig, role: str = "client", session: Any = None) -> None:
        self.cfg = cfg
        self.keys = arm_keys(cfg)
        self.token = read_token(cfg.auth.token_file)
        self._own = session is None
        self.session = session if session is not None else open_session(cfg, role)

    def call(
        self, rpc: str, request: dict[str, Any] | None = None, timeout: float = 5.0
    ) -> tuple[bool, dict[str, Any]]:
        """``rpc``: get | set_controller | set_impedance | reset_fault | pendant."""
        key = self.keys.pendant if rpc == "pendant" else self.keys.rpc(rpc)
        req = dict(request or {})
        if rpc != "get" and "token" not in req and self.token is not None:
            req["token"] = self.token
        return query(self.session, key, json.dumps(req).encode(), timeout)

    def close(self) -> None:
        if self._own:
            self.session.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
