"""Queryables answered by worker threads.

Zenoh's callback only puts the query into a bounded queue (never blocks, never calls Zenoh); one worker
thread per queryable parses the request, calls the handler (which may wait for the daemon's next cycle
boundary) and replies: ``reply`` with ``{"ok": true, ...}`` or ``reply_err`` with
``{"ok": false, "error": reason}``. A handler exception of any kind becomes a ``reply_err`` with a
reason; it never reaches Zenoh or the daemon's loop.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import threading
from collections.abc import Callable, Mapping
from typing import Any

from wamrt.api import payloads
from wamrt.api.payloads import RpcError

log = logging.getLogger(__name__)

Handler = Callable[[bytes | None], Mapping[str, Any]]
"""Request payload -> result fields (``ok`` is added); raises RpcError (or anything) to reject."""

QUEUE_DEPTH = 256
_STOP = object()
"""Put on a worker's queue by ``close``."""


class RpcServer:
    def __init__(self, session: Any, handlers: Mapping[str, Handler]) -> None:
        self._stop = threading.Event()
        self._queryables: list[Any] = []
        self._queues: list[queue.Queue[Any]] = []
        self._threads: list[threading.Thread] = []
        self.answered = 0
        self.rejected = 0
        self.busy = 0
        for key, handler in handlers.items():
            q: queue.Queue[Any] = queue.Queue(QUEUE_DEPTH)
            self._queues.append(q)
            self._queryables.append(session.declare_queryable(key, self._enqueue(q)))
            t = threading.Thread(target=self._serve, args=(key, handler, q), name=f"rpc {key}", daemon=True)
            t.start()
            self._threads.append(t)

    def _enqueue(self, q: queue.Queue[Any]) -> Callable[[Any], None]:
        def callback(query: Any) -> None:
            try:
                q.put_nowait(query)
            except queue.Full:
                self.busy += 1  # dropped: the querier times out (the worker is stuck or flooded)

        return callback

    def _serve(self, key: str, handler: Handler, q: queue.Queue[Any]) -> None:
        # Blocks until a query (or ``close``'s sentinel) arrives: an idle worker never wakes, so it never
        # asks for the GIL the loop thread holds between its system calls.
        while True:
            query = q.get()
            if query is _STOP or self._stop.is_set():
                return
            try:
                with query:
                    self._answer(key, handler, query)
            except Exception:
                log.exception("could not answer a query on %s", key)

    def _answer(self, key: str, handler: Handler, query: Any) -> None:
        try:
            p = query.payload
            result = handler(p.to_bytes() if p is not None else None)
        except RpcError as e:
            self.rejected += 1
            query.reply_err(payloads.error(str(e)))
            return
        except Exception as e:  # a reason, never a crash
            self.rejected += 1
            log.warning("%s: request failed: %s: %s", key, type(e).__name__, e)
            query.reply_err(payloads.error(f"{type(e).__name__}: {str(e)[:200]}"))
            return
        self.answered += 1
        query.reply(key, payloads.ok(result))

    def close(self) -> None:
        self._stop.set()
        for q in self._queues:
            while True:
                try:
                    q.put_nowait(_STOP)
                    break
                except queue.Full:  # a flooded worker: make room, the querier times out anyway
                    with contextlib.suppress(queue.Empty):
                        q.get_nowait()
        for t in self._threads:
            t.join(timeout=2.0)
        for qa in self._queryables:
            try:
                qa.undeclare()
            except Exception as e:
                log.debug("undeclare: %s", e)
