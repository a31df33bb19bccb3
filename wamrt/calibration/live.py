"""The calibration on the live arm: the daemon's own path, over Zenoh. Each pose is a ``rpc/move_to`` (the
daemon's joint-space move, then its hold in position control: phase ``pose``), the holding torque is read
from the state telemetry (``tau`` less ``dtau``, ``[telemetry] rate_hz`` samples a second), and
``rpc/resume_task`` gives the arm back to the daemon's task at the end (or on a failure).
"""

from __future__ import annotations

import json
import threading
import time
from typing import Any

from wamrt.api.client import Client
from wamrt.config import ProcessConfig
from wamrt.gravity.fit import CalibrationError
from wamrt.model.linalg2 import Vec2

MIN_SAMPLES = 10
"""Fewer state samples in a hold than this is a failure (telemetry lost)."""


class LiveSession:
    """An ``ArmSession`` on the daemon of ``cfg``'s arm (it must be active)."""

    def __init__(self, cfg: ProcessConfig, client: Client | None = None) -> None:
        self.client = client if client is not None else Client(cfg, "client")
        self._lock = threading.Lock()
        self._last: dict[str, Any] = {}
        self._samples: list[tuple[Vec2, Vec2]] | None = None
        self._sub = self.client.session.declare_subscriber(self.client.keys.state, self._on_state)
        deadline = time.monotonic() + 5.0
        while not self._last and time.monotonic() < deadline:
            time.sleep(0.05)
        if not self._last:
            raise CalibrationError("no state from the daemon within 5 s (is it running?)")
        self._check_active()

    def _on_state(self, sample: Any) -> None:
        msg = json.loads(sample.payload.to_bytes())
        with self._lock:
            self._last = msg
            if self._samples is not None and msg.get("phase") == "pose":
                q, tau, dtau = msg["q"], msg["tau"], msg["dtau"]
                self._samples.append(((q[0], q[1]), (tau[0] - dtau[0], tau[1] - dtau[1])))

    def _check_active(self) -> None:
        with self._lock:
            mode, fault = self._last.get("mode"), self._last.get("fault")
        if mode != "active":
            raise CalibrationError(f"the arm is {mode}{f' ({fault})' if fault else ''}: activate it first")

    def _call(self, rpc: str, request: dict[str, Any] | None = None) -> dict[str, Any]:
        ok, reply = self.client.call(rpc, request)
        if not ok:
            raise CalibrationError(f"rpc/{rpc}: {reply.get('error', reply)}")
        return reply

    def move_to(self, q: Vec2, speed: float) -> float:
        return float(self._call("move_to", {"q": list(q), "speed": speed})["duration_s"])

    def wait(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0.0:
            time.sleep(min(0.1, left))
            self._check_active()

    def average(self, seconds: float) -> tuple[Vec2, Vec2]:
        with self._lock:
            self._samples = []
        self.wait(seconds)
        with self._lock:
            got, self._samples = self._samples or [], None
        if len(got) < MIN_SAMPLES:
            raise CalibrationError(f"only {len(got)} state samples in a {seconds} s hold (telemetry lost?)")
        n = len(got)
        return (
            (sum(s[0][0] for s in got) / n, sum(s[0][1] for s in got) / n),
            (sum(s[1][0] for s in got) / n, sum(s[1][1] for s in got) / n),
        )

    def close(self) -> None:
        """Give the arm back to the task (when it still holds a pose) and close the session."""
        try:
            with self._lock:
                posing = self._last.get("phase") == "pose"
            if posing:
                self._call("resume_task")
        finally:
            self._sub.undeclare()
            self.client.close()
