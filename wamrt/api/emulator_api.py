"""The emulator's Zenoh API (``serve(node, cfg)``, called by ``wamrt emulator``).

- ``wam/<arm>/sim/truth``: ground truth at ``[telemetry] rate_hz`` (t, q, qd, x, f_contact, tau_applied);
- ``wam/<arm>/sim/cycles``: ground truth at every GET P the pucks answered, in batches every
  ``CYCLES_EVERY_S`` (binary rows, ``payloads.cycles_payload``; ``t_mono`` is the CLOCK_MONOTONIC time,
  the clock of the daemon's ``state.t_cycle``: a state sample and the truth of its cycle pair exactly);
- ``wam/<arm>/sim/rpc/pendant``: ``{"button": "activate"|"idle"|"estop"|"release", "token": T}``;
- ``wam/<arm>/sim/alive``: a liveliness token while the emulator runs.

``sim/truth`` and ``sim/cycles`` go out from a process of their own (:mod:`wamrt.api.emulator_publisher`,
fed by the answering thread through :mod:`wamrt.api.truth_ring`): the emulator process runs no Zenoh put.
"""

from __future__ import annotations

import contextlib
import logging
import os
import subprocess
import threading
import time
from collections.abc import Mapping
from typing import Any

from wamrt.api import payloads
from wamrt.api.auth import read_or_create_token
from wamrt.api.rpc import RpcServer
from wamrt.api.session import arm_keys, open_session
from wamrt.config import ProcessConfig

log = logging.getLogger(__name__)

CYCLES_EVERY_S = 0.05
"""How often the ``sim/cycles`` batch goes out, s."""
PUBLISHER_START_S = 20.0
"""How long the publisher process may take to declare its publishers, s."""


class EmulatorApi:
    def __init__(
        self, node: Any, cfg: ProcessConfig, session: Any = None, publisher_process: bool = True
    ) -> None:
        """``publisher_process``: publish from a process of its own when the node writes a truth ring
        (False, or a node without one: from a thread of this process)."""
        import zenoh

        self.node = node
        self.keys = keys = arm_keys(cfg)
        self.token = read_or_create_token(cfg.auth.token_file)
        self._own_session = session is None
        self.session = session if session is not None else open_session(cfg, "emulator")
        self.period = 1.0 / cfg.telemetry.rate_hz
        self.published = 0
        self._pub = self.session.declare_publisher(
            keys.sim_truth,
            encoding=zenoh.Encoding.APPLICATION_JSON,
            congestion_control=zenoh.CongestionControl.DROP,
        )
        self._cycles_pub = self.session.declare_publisher(
            keys.sim_cycles,
            encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
            congestion_control=zenoh.CongestionControl.BLOCK,
        )
        self._cycles_every = max(1, round(CYCLES_EVERY_S / self.period))
        self.cycles_published = 0
        self._alive = self.session.liveliness().declare_token(keys.sim_alive)
        self.rpc = RpcServer(self.session, {keys.pendant: self._pendant})
        self._stop = threading.Event()
        self._ring: Any = None
        self._proc: subprocess.Popen[str] | None = None
        self._thread: threading.Thread | None = None
        if not (publisher_process and hasattr(node, "attach_truth_ring") and self._start_process(cfg)):
            self._thread = threading.Thread(target=self._publish_loop, name="wamrt-sim-truth", daemon=True)
            self._thread.start()

    def _start_process(self, cfg: ProcessConfig) -> bool:
        """``sim/truth`` and ``sim/cycles`` from a process of their own (:mod:`wamrt.api.emulator_publisher`):
        a Zenoh put holds this process's interpreter for milliseconds at times, and with it the answers."""
        from wamrt.api.child_process import spawn_ready
        from wamrt.api.truth_ring import TruthRing
        from wamrt.settings import to_table

        self._ring = ring = TruthRing()
        opts = {"zenoh": to_table(cfg.zenoh), "rate_hz": 1.0 / self.period, "cycles_every_s": CYCLES_EVERY_S}
        proc, ok = spawn_ready("wamrt.api.emulator_publisher", ring.name, opts, PUBLISHER_START_S)
        self._proc = proc
        if not ok:
            proc.kill()
            proc.wait(2.0)
            ring.close()
            self._ring = self._proc = None
            log.warning(
                "the publisher process is not ready after %.0f s: sim/truth and sim/cycles from this process "
                "(replies may be late while it publishes)",
                PUBLISHER_START_S,
            )
            return False
        self.node.attach_truth_ring(ring)
        return True

    def _publish_loop(self) -> None:
        # Below the answering thread, above everything else: a publisher that the scheduler puts aside
        # while it holds the interpreter lock holds up the answers with it.
        prio = getattr(getattr(self.node, "options", None), "priority", 0)
        if prio > 1:
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio - 1))
        timing = getattr(self.node, "timing", None)
        next_t = time.monotonic()
        while not self._stop.is_set():
            next_t += self.period
            delay = next_t - time.monotonic()
            if delay < -self.period:  # fell behind (stall): skip the missed samples
                next_t = time.monotonic()
            elif delay > 0 and self._stop.wait(delay):
                return
            # Off the answering path: in the cycle's quiet part (at most a period late).
            wait_quiet = getattr(self.node, "wait_quiet", None)
            if wait_quiet is not None:
                wait_quiet(self.period)
            t0 = time.monotonic()
            try:
                self._pub.put(payloads.dumps(payloads.truth_message(self.node.truth())))
                self.published += 1
                if self.published % self._cycles_every == 0:
                    take = getattr(self.node, "take_cycles", None)
                    batch = take() if take is not None else []
                    if batch:
                        self._cycles_pub.put(payloads.cycles_payload(batch))
                        self.cycles_published += 1
                if timing is not None:
                    timing.interval("publication", t0, time.monotonic())
            except Exception:
                if self._stop.is_set():
                    return
                log.exception("sim/truth publisher")
                self._stop.wait(0.1)

    def _pendant(self, payload: bytes | None) -> Mapping[str, Any]:
        req = payloads.parse_request(payload, ("button",), self.token)
        button = payloads.pendant_request(req)
        self.node.press(button)
        status = self.node.status()
        return {"button": button, "safety_mode": status.get("safety_mode")}

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        if self._ring is not None:
            self.node.attach_truth_ring(None)
            self._ring.stop()
            if self._proc is not None:
                try:
                    self._proc.wait(2.0)
                except subprocess.TimeoutExpired:
                    self._proc.kill()
                    self._proc.wait(2.0)
            self._ring.close()
        self.rpc.close()
        for ent in (self._alive, self._pub, self._cycles_pub):
            with contextlib.suppress(Exception):
                ent.undeclare()
        if self._own_session:
            with contextlib.suppress(Exception):
                self.session.close()


def serve(node: Any, cfg: ProcessConfig) -> EmulatorApi:
    """Start the emulator's Zenoh API; ``.close()`` stops it."""
    return EmulatorApi(node, cfg)
