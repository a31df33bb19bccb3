"""The dashboard's only connection to the system: a Zenoh session subscribed to ``wam/<arm>/state``,
``wam/<arm>/events`` and ``wam/<arm>/sim/truth``, the daemon's RPCs (docs/telemetry.md), and, where an
emulator answers (its liveliness token ``wam/<arm>/sim/alive``), its pendant.

The session comes from the project's helper (``wamrt.api.session.open_session(cfg, role)``) when it is
installed; until then a client-side session is opened here from ``[zenoh]`` (connect to the daemon's listen
endpoints, no listening, no multicast scouting).
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from dashboard.store import TelemetryStore
from wamrt.api.client import RpcFailedError, query
from wamrt.config import ProcessConfig

log = logging.getLogger(__name__)

RPC_TIMEOUT_S = 2.0


def _fallback_session(cfg: ProcessConfig) -> Any:
    import zenoh

    z = cfg.zenoh
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("peer"))
    endpoints = list(z.connect) or list(z.listen)
    conf.insert_json5("connect/endpoints", json.dumps(endpoints))
    conf.insert_json5("listen/endpoints", json.dumps([]))
    conf.insert_json5("scouting/multicast/enabled", json.dumps(bool(z.multicast_scouting)))
    return zenoh.open(conf)


def open_session(cfg: ProcessConfig, role: str = "dashboard") -> Any:
    """A Zenoh session for a client of the daemon (the project's helper when available)."""
    try:
        from wamrt.api import session as api_session  # type: ignore[attr-defined,unused-ignore]
    except ImportError:
        return _fallback_session(cfg)
    fn: Callable[..., Any] = api_session.open_session
    return fn(cfg, role)


def _payload_json(sample_or_reply: Any) -> Any:
    return json.loads(sample_or_reply.payload.to_bytes())


class RpcResult(dict[str, Any]):
    """An RPC reply: ``{"ok": true, ...}`` or ``{"ok": false, "error": reason}``."""

    @property
    def ok(self) -> bool:
        return bool(self.get("ok"))

    @property
    def error(self) -> str:
        return str(self.get("error", ""))


class DaemonClient:
    """Subscriptions into a TelemetryStore plus the RPCs; ``token`` None: read-only (no RPC that changes
    anything is sent)."""

    def __init__(
        self,
        cfg: ProcessConfig,
        store: TelemetryStore,
        token: str | None,
        session: Any = None,
        on_event: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.arm = cfg.zenoh.arm
        self.store = store
        self.token = token
        self.session = session if session is not None else open_session(cfg, "dashboard")
        self._own_session = session is None
        self.events: deque[dict[str, Any]] = deque(maxlen=200)
        self._on_event = on_event
        self._lock = threading.Lock()
        self.emulator_present = False
        """An emulator of this arm is on the network (its liveliness token is up): its pendant is offered."""
        self._subs = [
            self.session.declare_subscriber(f"wam/{self.arm}/state", self._on_state),
            self.session.declare_subscriber(f"wam/{self.arm}/sim/truth", self._on_truth),
            self.session.declare_subscriber(f"wam/{self.arm}/events", self._on_events),
            self.session.liveliness().declare_subscriber(
                f"wam/{self.arm}/sim/alive", self._on_emulator, history=True
            ),
        ]

    @property
    def read_only(self) -> bool:
        return self.token is None

    # -- subscriptions (Zenoh threads) ----------------------------------------------------------------

    def _on_state(self, sample: Any) -> None:
        try:
            st = _payload_json(sample)
        except (ValueError, UnicodeDecodeError):
            return
        if isinstance(st, dict):
            self.store.add_state(st, time.monotonic())

    def _on_truth(self, sample: Any) -> None:
        try:
            tr = _payload_json(sample)
        except (ValueError, UnicodeDecodeError):
            return
        if isinstance(tr, dict):
            self.store.add_truth(tr)

    def _on_emulator(self, sample: Any) -> None:
        import zenoh

        self.emulator_present = sample.kind == zenoh.SampleKind.PUT

    def _on_events(self, sample: Any) -> None:
        try:
            ev = _payload_json(sample)
        except (ValueError, UnicodeDecodeError):
            return
        if isinstance(ev, dict):
            self.events.append(ev)
            if self._on_event is not None:
                with contextlib.suppress(Exception):
                    self._on_event(ev)

    # -- RPC ------------------------------------------------------------------------------------------

    def query(
        self, key: str, request: dict[str, Any] | None = None, timeout: float = RPC_TIMEOUT_S
    ) -> RpcResult:
        """One query; the first reply as an RpcResult (a timeout or a malformed reply is an error result)."""
        payload = json.dumps(request).encode() if request is not None else None
        try:
            ok, body = query(self.session, key, payload, timeout)
        except RpcFailedError as e:
            return RpcResult(ok=False, error=str(e))
        except Exception as e:  # zenoh errors (session closed, ...)
            return RpcResult(ok=False, error=f"{key}: {e}")
        out = RpcResult(body)
        out["ok"] = ok
        if not ok:
            out.setdefault("error", "rejected")
        return out

    def _control(self, key: str, request: dict[str, Any]) -> RpcResult:
        if self.token is None:
            return RpcResult(ok=False, error="read-only dashboard: no control token")
        return self.query(key, {**request, "token": self.token})

    def get(self) -> RpcResult:
        return self.query(f"wam/{self.arm}/rpc/get")

    def set_controller(self, name: str) -> RpcResult:
        return self._control(f"wam/{self.arm}/rpc/set_controller", {"controller": name})

    def set_impedance(self, request: dict[str, Any]) -> RpcResult:
        return self._control(f"wam/{self.arm}/rpc/set_impedance", request)

    def reset_fault(self) -> RpcResult:
        return self._control(f"wam/{self.arm}/rpc/reset_fault", {})

    def estop(self) -> RpcResult:
        """The daemon's host E-stop (the safety puck to E-stop, zero torque)."""
        return self._control(f"wam/{self.arm}/rpc/estop", {})

    def idle(self) -> RpcResult:
        return self._control(f"wam/{self.arm}/rpc/idle", {})

    def activate(self) -> RpcResult:
        return self._control(f"wam/{self.arm}/rpc/activate", {})

    def pendant(self, button: str) -> RpcResult:
        """The emulator's pendant (only where an emulator answers: ``emulator_present``)."""
        return self._control(f"wam/{self.arm}/sim/rpc/pendant", {"button": button})

    def close(self) -> None:
        for s in self._subs:
            with contextlib.suppress(Exception):
                s.undeclare()
        self._subs = []
        if self._own_session:
            with contextlib.suppress(Exception):
                self.session.close()
