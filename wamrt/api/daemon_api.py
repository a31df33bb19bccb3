"""The daemon's Zenoh API (``serve(daemon, cfg)``, called by ``wamrt daemon``).

- ``wam/<arm>/state``: one JSON message per telemetry snapshot (``[telemetry] rate_hz``); ``seq`` gaps
  mean dropped snapshots. Two publishers (``publisher=``, else ``[telemetry] publisher``,
  else ``DEFAULT_PUBLISHER``):

  - ``"process"``: the daemon's ``telemetry`` queue is replaced by a shared-memory ring
    (``wamrt.api.shm_ring.RingWriter``: the loop packs each snapshot into a fixed-size record, a few us)
    and a publisher process (``wamrt.api.publisher_proc``, a Zenoh client of this session) formats and
    publishes: no JSON work holds the daemon's GIL. Falls back to ``"thread"`` if the process cannot start;
  - ``"thread"``: a thread of this process drains the drop-oldest queue, formats and publishes.

- ``wam/<arm>/events``: the daemon's events (a thread of this process, both publishers).
- ``wam/<arm>/alive``: a liveliness token while the daemon runs.
- ``wam/<arm>/rpc/{get,set_controller,set_impedance,reset_fault,estop,idle,activate,move_to,resume_task}``:
  queryables
  (``wamrt.api.rpc``); all but ``get`` need the control token.

Nothing here waits for the loop thread, and the only code of this package the loop runs is
``RingWriter.put`` (struct packing into shared memory, never blocking): the publishers only read the
queues, the ring and the loop's timing ring, the RPC workers only call the daemon's thread-safe request
methods. ``serve`` must be called before ``daemon.start()`` (as ``wamrt daemon`` does) or at least before
the loop's snapshots matter: the ring replaces ``daemon.telemetry`` when the publisher process is ready.
"""

from __future__ import annotations

import collections
import contextlib
import logging
import subprocess
import threading
import time
from collections.abc import Mapping
from typing import Any

from wamrt.api import payloads
from wamrt.api.auth import read_or_create_token
from wamrt.api.child_process import spawn_ready
from wamrt.api.payloads import IMPEDANCE_FIELDS, RpcError
from wamrt.api.rpc import RpcServer
from wamrt.api.session import arm_keys, open_session
from wamrt.config import ProcessConfig
from wamrt.rt.daemon import ControlDaemon
from wamrt.settings import to_table
from wamrt.stats import percentile

log = logging.getLogger(__name__)

P99_WINDOW_S = 2.0
"""The state's ``loop.period_error_us_p99`` covers the last this many seconds of cycles."""
P99_EVERY_S = 0.25
ACTIVATE_WAIT_S = 0.3
"""How long ``rpc/activate`` waits for the daemon to become active after asking the safety puck, s (its MODE
is read every 50 ms)."""
PUBLISHERS = ("process", "thread")
DEFAULT_PUBLISHER = "process"
PUBLISHER_START_S = 30.0
"""How long the publisher process may take to import, connect and declare (a slow, loaded machine)."""


class LoopStats:
    """Rolling p99 of the loop's period error, read from the daemon's timing ring (not from snapshots,
    which are decimated) without touching the loop."""

    def __init__(self, daemon: Any) -> None:
        self.d = daemon
        self._window: collections.deque[float] = collections.deque(
            maxlen=max(16, int(P99_WINDOW_S * float(getattr(daemon, "rate_hz", 500.0))))
        )
        self._last_i = daemon.rings.recorded
        self._next = 0.0
        self.p99: float | None = None

    def update(self) -> None:
        d = self.d
        ring = d.rings.period_err_us
        i1 = d.rings.recorded
        n = len(ring)
        i0 = max(self._last_i, i1 - min(n, self._window.maxlen or n))
        self._last_i = i1
        mask = n - 1
        self._window.extend(ring[i & mask] for i in range(i0, i1))
        now = time.monotonic()
        if now >= self._next and self._window:
            self._next = now + P99_EVERY_S
            self.p99 = percentile(self._window, 0.99)


def publisher_kind(cfg: ProcessConfig, publisher: str | None = None) -> str:
    """``publisher`` (a bench's choice), else ``[telemetry] publisher``, else ``DEFAULT_PUBLISHER``."""
    kind = publisher or getattr(cfg.telemetry, "publisher", None) or DEFAULT_PUBLISHER
    if kind not in PUBLISHERS:
        raise ValueError(f"telemetry publisher: expected one of {', '.join(PUBLISHERS)}, got {kind!r}")
    return kind


class DaemonApi:
    def __init__(
        self, daemon: ControlDaemon, cfg: ProcessConfig, session: Any = None, publisher: str | None = None
    ) -> None:
        import zenoh

        self.daemon = daemon
        self.cfg = cfg
        self.keys = keys = arm_keys(cfg)
        self.token = read_or_create_token(cfg.auth.token_file)
        self._own_session = session is None
        self.session = session if session is not None else open_session(cfg, "daemon")
        self._published = 0
        self.events_published = 0
        json_enc = zenoh.Encoding.APPLICATION_JSON
        self._state_pub = self.session.declare_publisher(
            keys.state, encoding=json_enc, congestion_control=zenoh.CongestionControl.DROP
        )
        self._events_pub = self.session.declare_publisher(
            keys.events, encoding=json_enc, congestion_control=zenoh.CongestionControl.BLOCK
        )
        self._alive = self.session.liveliness().declare_token(keys.alive)
        self._gains: Mapping[str, Any] = {}
        with contextlib.suppress(Exception):
            self._gains = daemon.cycle.estimator.observer.gains()
        self._observer = payloads.observer_json(self._gains)
        self._stats = LoopStats(daemon)
        self._stop = threading.Event()
        self.rpc = RpcServer(
            self.session,
            {
                keys.rpc("get"): self._get,
                keys.rpc("set_controller"): self._set_controller,
                keys.rpc("set_impedance"): self._set_impedance,
                keys.rpc("reset_fault"): self._reset_fault,
                keys.rpc("estop"): self._estop,
                keys.rpc("idle"): self._idle,
                keys.rpc("activate"): self._activate,
                keys.rpc("move_to"): self._move_to,
                keys.rpc("resume_task"): self._resume_task,
            },
        )
        self.publisher = publisher_kind(cfg, publisher)
        self._ring: Any = None
        self._proc: subprocess.Popen[str] | None = None
        self._queue: Any = None
        if self.publisher == "process":
            try:
                self._start_process()
            except Exception as e:
                log.warning("telemetry publisher process failed (%s): publishing from a thread", e)
                self._stop_process()
                self.publisher = "thread"
        target = self._side_loop if self.publisher == "process" else self._publish_loop
        self._thread = threading.Thread(target=target, name="wamrt-telemetry", daemon=True)
        self._thread.start()

    @property
    def thread_ident(self) -> int | None:
        """The thread that alone reads the daemon's telemetry and event queues."""
        return self._thread.ident

    # -- telemetry through the publisher process ---------------------------------------------------------

    def _start_process(self) -> None:
        from wamrt.api.shm_ring import RingWriter

        d = self.daemon
        self._ring = RingWriter(4096, self._gains)
        self._spawn()
        self._queue = d.telemetry
        d.telemetry = self._ring  # the loop writes records from its next snapshot on

    def _spawn(self) -> None:
        opts = {
            "zenoh": to_table(self.cfg.zenoh),
            "rate_hz": float(self.cfg.telemetry.rate_hz),
            "avoid_cpu": self.cfg.loop.cpu if self.cfg.loop.cpu >= 0 else None,
        }
        proc, ok = spawn_ready("wamrt.api.publisher_proc", self._ring.name, opts, PUBLISHER_START_S)
        self._proc = proc
        if not ok:
            raise RuntimeError(f"not ready after {PUBLISHER_START_S} s (exit code {proc.poll()})")

    def _side_loop(self) -> None:
        """Process publisher: events, the loop's p99 into the ring (4 Hz), restart a dead publisher."""
        d = self.daemon
        next_p99 = 0.0
        while not self._stop.is_set():
            try:
                for ev in d.events.get_all(P99_EVERY_S):
                    self._events_pub.put(payloads.dumps(ev))
                    self.events_published += 1
                now = time.monotonic()
                if now >= next_p99:
                    next_p99 = now + P99_EVERY_S
                    self._stats.update()
                    self._ring.set_p99(self._stats.p99)
                    if self._proc is not None and self._proc.poll() is not None and not self._stop.is_set():
                        log.warning("telemetry publisher process ended (%s): restart", self._proc.returncode)
                        self._spawn()
            except Exception:
                if self._stop.is_set():
                    return
                log.exception("telemetry side thread")
                self._stop.wait(1.0)

    def _stop_process(self) -> None:
        d = self.daemon
        if self._queue is not None and d.telemetry is self._ring:
            d.telemetry = self._queue
        if self._ring is not None:
            self._ring.stop()
        proc = self._proc
        if proc is not None:
            try:
                proc.wait(3.0)
            except subprocess.TimeoutExpired:
                proc.terminate()
                try:
                    proc.wait(2.0)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            if proc.stdout is not None:
                proc.stdout.close()
        if self._ring is not None:
            time.sleep(0.05)  # a put the loop may be in when the queue was swapped back
            self._ring.close()

    @property
    def published(self) -> int:
        """State messages published so far."""
        if self.publisher == "process" and self._ring is not None and self._ring.is_open:
            return int(self._ring.published)
        return self._published

    @property
    def state_dropped(self) -> int:
        """Snapshots lost before publication (``loop.telemetry_dropped``)."""
        if self.publisher == "process":
            return int(self._ring.dropped)
        return int(self.daemon.telemetry.dropped)

    # -- telemetry from a thread of this process ---------------------------------------------------------

    # -- telemetry -------------------------------------------------------------------------------------

    def _publish_loop(self) -> None:
        d = self.daemon
        while not self._stop.is_set():
            try:
                snaps = d.telemetry.get_all(0.1)
                for ev in d.events.get_all(0.0):
                    self._events_pub.put(payloads.dumps(ev))
                    self.events_published += 1
                if snaps:
                    self._publish_states(snaps)
            except Exception:  # keep publishing; never take the daemon down
                if self._stop.is_set():
                    return
                log.exception("telemetry publisher")
                time.sleep(0.1)

    def _publish_states(self, snaps: list[Any]) -> None:
        """``payloads.state_bytes``: the same bytes as ``dumps(state_message(...))`` at a third of the cost
        (this thread shares the GIL with the loop)."""
        d = self.daemon
        self._stats.update()
        p99 = self._stats.p99
        dropped = d.telemetry.dropped
        put = self._state_pub.put
        for s in snaps:
            if s.gains:
                self._set_gains(s.gains)
            put(payloads.state_bytes(s, self._observer, p99, dropped))
            self._published += 1

    def _set_gains(self, gains: Mapping[str, Any]) -> None:
        if gains != self._gains:
            self._gains = gains
            self._observer = payloads.observer_json(gains)

    # -- RPC ---------------------------------------------------------------------------------------------

    def _stamp(self, result: Mapping[str, Any]) -> dict[str, Any]:
        """The daemon's result plus ``seq`` (the last telemetry seq) and ``cycle`` when the reply left."""
        return {**result, "arm": self.keys.arm, "seq": self.daemon.seq, "cycle": self.daemon.cycles}

    def _get(self, payload: bytes | None) -> Mapping[str, Any]:
        payloads.parse_request(payload, (), None, allow_empty=True)
        return self._stamp(self.daemon.status())

    def _set_controller(self, payload: bytes | None) -> Mapping[str, Any]:
        req = payloads.parse_request(payload, ("controller",), self.token)
        name = payloads.controller_request(req)
        return self._stamp(_call(self.daemon.set_controller, name))

    def _set_impedance(self, payload: bytes | None) -> Mapping[str, Any]:
        req = payloads.parse_request(payload, IMPEDANCE_FIELDS, self.token)
        return self._stamp(_call(self.daemon.set_impedance, payloads.impedance_request(req)))

    def _reset_fault(self, payload: bytes | None) -> Mapping[str, Any]:
        payloads.parse_request(payload, (), self.token)
        return self._stamp(_call(self.daemon.reset_fault))

    def _estop(self, payload: bytes | None) -> Mapping[str, Any]:
        payloads.parse_request(payload, (), self.token)
        return self._stamp(_call(self.daemon.estop))

    def _idle(self, payload: bytes | None) -> Mapping[str, Any]:
        payloads.parse_request(payload, (), self.token)
        return self._stamp(_call(self.daemon.idle))

    def _move_to(self, payload: bytes | None) -> Mapping[str, Any]:
        """A joint-space move to ``q`` at ``speed``, then its hold in position control (the arm active)."""
        req = payloads.parse_request(payload, ("q", "speed"), self.token)
        return self._stamp(_call(self.daemon.move_to, req.get("q"), req.get("speed", 0.5)))

    def _resume_task(self, payload: bytes | None) -> Mapping[str, Any]:
        payloads.parse_request(payload, (), self.token)
        return self._stamp(_call(self.daemon.resume_task))

    def _activate(self, payload: bytes | None) -> Mapping[str, Any]:
        """Activate; when the safety puck has to be asked, wait (in this RPC worker, not the loop) for the
        daemon to become active, and say so when the safety module ignored the host."""
        payloads.parse_request(payload, (), self.token)
        result = _call(self.daemon.activate)
        deadline = time.monotonic() + ACTIVATE_WAIT_S
        while self.daemon.mode != "active" and time.monotonic() < deadline:
            time.sleep(0.01)
        if self.daemon.mode != "active":
            raise RpcError(
                f"the arm stays {self.daemon.mode}: the safety module ignores a host's activate from idle "
                "(libbarrett's SafetyModule); press Shift-Activate on the pendant"
            )
        return self._stamp({**result, "mode": "active"})

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        if self.publisher == "process":
            self._stop_process()
            self._published = self._ring.published_at_close
        self.rpc.close()
        for ent in (self._alive, self._state_pub, self._events_pub):
            with contextlib.suppress(Exception):
                ent.undeclare()
        if self._own_session:
            with contextlib.suppress(Exception):
                self.session.close()


def _call(fn: Any, *args: Any) -> Mapping[str, Any]:
    from wamrt.rt.commands import RequestRejectedError

    try:
        result: Mapping[str, Any] = fn(*args)
    except RequestRejectedError as e:
        raise RpcError(str(e)) from None
    return result


def serve(daemon: ControlDaemon, cfg: ProcessConfig) -> DaemonApi:
    """Start the daemon's Zenoh API; ``.close()`` stops it."""
    return DaemonApi(daemon, cfg)
