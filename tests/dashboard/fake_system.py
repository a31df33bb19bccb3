"""A stand-in for the daemon and the emulator on Zenoh, for the dashboard's unit tests only: publishes
``state`` and ``sim/truth`` at 100 Hz and answers the daemon's RPCs (docs/telemetry.md; token checked,
impedance bounds checked, a rejected request changes nothing)."""

from __future__ import annotations

import json
import math
import threading
import time
from typing import Any

import zenoh

from wamrt.ports import free_tcp_port


def free_port() -> int:
    return free_tcp_port()


class FakeSystem:
    def __init__(self, port: int, token: str, arm: str = "wam0", rate_hz: float = 100.0) -> None:
        self.endpoint = f"tcp/127.0.0.1:{port}"
        conf = zenoh.Config()
        conf.insert_json5("mode", '"peer"')
        conf.insert_json5("listen/endpoints", json.dumps([self.endpoint]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        self.session = zenoh.open(conf)
        self.token = token
        self.arm = arm
        self.rate_hz = rate_hz
        self.controller = "smc"
        self.mode = "active"
        self.fault = ""
        self.imp = {"M_d": [2.0, 2.0], "B_d": [40.0, 40.0], "K_d": [200.0, 200.0]}
        self.requests: list[tuple[str, dict[str, Any]]] = []
        self._stop = threading.Event()
        p = f"wam/{arm}"
        self._q = [
            self.session.declare_queryable(f"{p}/rpc/get", self._get),
            self.session.declare_queryable(f"{p}/rpc/set_controller", self._set_controller),
            self.session.declare_queryable(f"{p}/rpc/set_impedance", self._set_impedance),
            self.session.declare_queryable(f"{p}/rpc/reset_fault", self._reset),
            self.session.declare_queryable(f"{p}/sim/rpc/pendant", self._pendant),
            self.session.declare_queryable(f"{p}/rpc/estop", self._estop),
            self.session.declare_queryable(f"{p}/rpc/idle", self._idle),
            self.session.declare_queryable(f"{p}/rpc/activate", self._activate),
        ]
        self._emulator: Any = None
        self.set_emulator(True)
        self._pub = self.session.declare_publisher(f"{p}/state")
        self._truth = self.session.declare_publisher(f"{p}/sim/truth")
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _table(self) -> dict[str, Any]:
        return {k: [[v[0], 0.0], [0.0, v[1]]] for k, v in self.imp.items()}

    def _reply(self, query: Any, ok: bool, body: dict[str, Any]) -> None:
        if ok:
            query.reply(query.key_expr, json.dumps({"ok": True, **body}))
        else:
            query.reply_err(json.dumps({"ok": False, **body}))

    def _req(self, query: Any, name: str) -> dict[str, Any] | None:
        try:
            req = json.loads(query.payload.to_bytes()) if query.payload is not None else {}
        except ValueError:
            self._reply(query, False, {"error": "payload is not JSON"})
            return None
        self.requests.append((name, req))
        if req.get("token") != self.token:
            self._reply(query, False, {"error": "bad or missing token"})
            return None
        return dict(req)

    def _get(self, query: Any) -> None:
        self._reply(
            query,
            True,
            {
                "mode": self.mode,
                "controller": self.controller,
                "controllers": ["smc", "id", "position", "gravity", "idle"],
                "impedance": {"target": self._table(), "effective": self._table()},
                "impedance_bounds": {"M_d": [0.1, 50.0], "B_d": [0.0, 2000.0], "K_d": [0.0, 5000.0]},
            },
        )

    def _set_controller(self, query: Any) -> None:
        req = self._req(query, "set_controller")
        if req is None:
            return
        if req.get("controller") not in ("smc", "id", "position", "gravity", "idle"):
            self._reply(query, False, {"error": f"unknown controller {req.get('controller')!r}"})
            return
        self.controller = req["controller"]
        self._reply(query, True, {"controller": self.controller})

    def _set_impedance(self, query: Any) -> None:
        req = self._req(query, "set_impedance")
        if req is None:
            return
        bounds = {"M_d": (0.1, 50.0), "B_d": (0.0, 2000.0), "K_d": (0.0, 5000.0)}
        new = dict(self.imp)
        for name in ("M_d", "B_d", "K_d"):
            if name in req:
                v = [float(x) for x in req[name]]
                lo, hi = bounds[name]
                if min(v) < lo or max(v) > hi:
                    self._reply(query, False, {"error": f"{name}: must be within {lo} .. {hi}, got {v}"})
                    return
                new[name] = v
        self.imp = new
        self._reply(query, True, {"target": self._table(), "effective": self._table()})

    def _reset(self, query: Any) -> None:
        if self._req(query, "reset_fault") is None:
            return
        if self.mode != "fault":
            self._reply(query, False, {"error": f"no fault to reset (mode {self.mode})"})
            return
        self.mode, self.fault = "idle", ""
        self._reply(query, True, {"mode": self.mode})

    def set_emulator(self, present: bool) -> None:
        """The emulator's liveliness token up (an emulated pendant to offer) or down (a real arm)."""
        if present and self._emulator is None:
            self._emulator = self.session.liveliness().declare_token(f"wam/{self.arm}/sim/alive")
        elif not present and self._emulator is not None:
            self._emulator.undeclare()
            self._emulator = None

    def _estop(self, query: Any) -> None:
        if self._req(query, "estop") is None:
            return
        self.mode, self.fault = "fault", "estop (host)"
        self._reply(query, True, {"mode": self.mode, "fault": self.fault})

    def _idle(self, query: Any) -> None:
        if self._req(query, "idle") is None:
            return
        if self.mode == "fault":
            self._reply(query, False, {"error": f"fault active ({self.fault}): reset the fault first"})
            return
        self.mode = "idle"
        self._reply(query, True, {"mode": self.mode})

    def _activate(self, query: Any) -> None:
        """As a WAM's safety module: a host cannot activate an idle arm."""
        if self._req(query, "activate") is None:
            return
        if self.mode != "active":
            self._reply(
                query, False, {"error": f"the arm stays {self.mode}: press Shift-Activate on the pendant"}
            )
            return
        self._reply(query, True, {"mode": self.mode, "safety": "active"})

    def _pendant(self, query: Any) -> None:
        req = self._req(query, "pendant")
        if req is None:
            return
        b = req.get("button")
        if b == "estop":
            self.mode, self.fault = "fault", "estop"
        elif b == "activate" and self.mode != "fault":
            self.mode = "active"
        elif b == "idle" and self.mode != "fault":
            self.mode = "idle"
        self._reply(query, True, {"button": b})

    def _run(self) -> None:
        seq = 0
        t0 = time.monotonic()
        dt = 1.0 / self.rate_hz
        nxt = t0
        while not self._stop.is_set():
            t = time.monotonic() - t0
            seq += 1
            q = [-1.0 + 0.3 * math.sin(t), 1.5 + 0.2 * math.cos(t)]
            x = [0.05 + 0.05 * math.sin(t), 0.5 + 0.1 * math.cos(t)]
            f = [-10.0 - 5.0 * math.sin(2 * t), 2.0 * math.cos(3 * t)]
            st = {
                "t": t,
                "seq": seq,
                "controller": self.controller,
                "mode": self.mode,
                "fault": self.fault,
                "q": q,
                "qd_hat": [0.0, 0.0],
                "tau": [1.0 * math.sin(t), 0.5],
                "x": x,
                "x_d": x,
                "xd_hat": [0.0, 0.0],
                "f_hat": f,
                "i_e": [0.1 * math.sin(5 * t), 0.0],
                "s": [0.0, 0.0],
                "observer": {"gains": {"k1": 5.0 + math.sin(t), "k2": 3.0}} if seq % 10 == 0 else {},
                "impedance": {"effective": self._table(), "target": self._table()},
                "loop": {"period_error_us_p99": 40.0, "compute_us": 120.0, "overruns": 0},
            }
            self._pub.put(json.dumps(st))
            self._truth.put(
                json.dumps(
                    {
                        "t": t,
                        "q": q,
                        "qd": [0, 0],
                        "x": x,
                        "f_contact": [f[0] + 0.5, f[1]],
                        "tau_applied": [0, 0],
                    }
                )
            )
            nxt += dt
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        for q in self._q:
            q.undeclare()
        self.session.close()
