"""The dashboard against a fake daemon/emulator on real Zenoh (no browser): telemetry arrives, RPCs carry
the token, rejections are shown, read-only sends nothing, the share tunnel is off, loopback binding."""

from __future__ import annotations

import time
from collections.abc import Iterator
from types import SimpleNamespace
from typing import Any

import pytest
from fake_system import FakeSystem, free_port

from wamrt.config import ProcessConfig
from wamrt.settings import replace


def _wait(pred: Any, timeout: float = 15.0) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.05)
    return False


@pytest.fixture()
def fake() -> Iterator[FakeSystem]:
    f = FakeSystem(free_port(), "secret-token")
    yield f
    f.close()


def _cfg(fake: FakeSystem) -> ProcessConfig:
    cfg = ProcessConfig()
    return replace(cfg, zenoh=replace(cfg.zenoh, listen=(), connect=(fake.endpoint,)))


def test_dashboard_receives_telemetry_and_sends_requests(fake: FakeSystem) -> None:
    from dashboard.app import Dashboard

    d = Dashboard(_cfg(fake), port=free_port(), token="secret-token", plot_hz=20.0)
    d.start()
    try:
        assert d.host == "127.0.0.1"
        assert _wait(lambda: d.store.total > 50), "no telemetry"
        assert _wait(lambda: d.plot_updates > 2), "plots not updated"
        assert d.store.truth_received > 0
        # seeded from rpc/get
        assert d.imp_inputs["K_d"][0].value == 200.0
        r = d.client.set_controller("id")
        assert r.ok and fake.controller == "id"
        assert fake.requests[-1][1]["token"] == "secret-token"
        d.imp_inputs["K_d"][0].value = 321.0
        d._apply_impedance()
        assert fake.imp["K_d"] == [321.0, 200.0]
        assert "accepted" in d._imp_message
        d.imp_inputs["K_d"][0].value = 9000.0
        d._apply_impedance()
        assert fake.imp["K_d"] == [321.0, 200.0]
        assert "rejected" in d._imp_message and "K_d" in d._imp_message
        # banner follows the mode
        # the daemon's E-stop, reset and activate (the emulated pendant only while an emulator answers)
        assert _wait(lambda: d.pendant_folder.visible)
        d._estop()
        assert fake.requests[-1][0] == "estop"
        assert _wait(lambda: 'data-mode="fault"' in d.banner.content)
        assert "estop" in d.banner.content
        d._arm_request("reset fault", d.client.reset_fault)
        assert _wait(lambda: 'data-mode="idle"' in d.banner.content)
        d._arm_request("activate", d.client.activate)
        assert "rejected" in d._arm_message and "pendant" in d._arm_message  # a host cannot activate
        d._pendant("activate")
        assert _wait(lambda: 'data-mode="active"' in d.banner.content)
        fake.set_emulator(False)  # a real arm: no emulated pendant to offer
        assert _wait(lambda: not d.pendant_folder.visible)
        # the share tunnel cannot be requested
        from viser import _messages

        # a client's share request reaches viser's handler, which opens nothing on this server
        handlers = d.server._websock_server._incoming_handlers.get(_messages.ShareUrlRequest, [])
        assert handlers
        for handler in handlers:
            handler(0, _messages.ShareUrlRequest())
        time.sleep(0.3)  # viser runs the request on a worker thread
        assert d.server._share_tunnel is None
        assert d.server.request_share_url() is None
    finally:
        d.stop()


def test_an_operator_pick_is_not_undone_before_its_callback_runs(fake: FakeSystem) -> None:
    """viser stores a client's pick, then runs the callback on a worker thread; a state sync in between
    must not put the daemon's controller back, or the callback would request the old one."""
    from dashboard.app import CTRL_HOLD_S, Dashboard

    d = Dashboard(_cfg(fake), port=free_port(), token="secret-token", plot_hz=20.0)
    d.start()
    try:
        assert _wait(lambda: (d.store.latest_state or {}).get("controller") == "smc"), "no state"
        time.sleep(CTRL_HOLD_S + 0.1)  # the seed's own write is past its hold
        # What viser's message handler leaves before the callback runs (private, as there is no client).
        d.ctrl._impl.value = "id"
        d.ctrl._impl.update_timestamp = time.time()
        d._update_status()
        assert d.ctrl.value == "id"
        d._on_controller(SimpleNamespace(client=object()))
        assert fake.controller == "id"
        # with no pick pending, the selector follows the daemon (another operator changed it)
        fake.controller = "gravity"
        assert _wait(lambda: d.ctrl.value == "gravity", CTRL_HOLD_S + 5.0)
    finally:
        d.stop()


def test_read_only_dashboard_sends_nothing(fake: FakeSystem) -> None:
    from dashboard.app import Dashboard

    d = Dashboard(_cfg(fake), port=free_port(), token=None)
    d.start()
    try:
        assert d.read_only and d.btn_apply.disabled and d.ctrl.disabled
        assert _wait(lambda: d.store.total > 10)
        n = len(fake.requests)
        r = d.client.set_controller("id")
        assert not r.ok and "read-only" in r.error
        d._apply_impedance()
        assert len(fake.requests) == n and fake.controller == "smc"
        assert "read-only" in d.banner.content
    finally:
        d.stop()


def test_the_client_reports_a_missing_daemon() -> None:
    from dashboard.client import DaemonClient
    from dashboard.store import TelemetryStore

    cfg = ProcessConfig()
    cfg = replace(cfg, zenoh=replace(cfg.zenoh, listen=(), connect=(f"tcp/127.0.0.1:{free_port()}",)))
    link = DaemonClient(cfg, TelemetryStore(), "t")
    try:
        r = link.query("wam/wam0/rpc/get", timeout=0.5)
        assert not r.ok and r.error
    finally:
        link.close()


def test_the_estimate_marker_shows_stuck_joints_and_irregular_cycles(fake: FakeSystem) -> None:
    """Active, no flags: ESTIMATE OK with the phase; a joint stuck in friction, or incomplete / late cycles
    within the last second, turn it to ESTIMATE DEGRADED naming the cause (for two seconds); empty unless
    active."""
    from dashboard.app import Dashboard

    d = Dashboard(_cfg(fake), port=free_port(), token="secret-token")
    try:

        def state(**kw: Any) -> dict[str, Any]:
            loop = {
                "incomplete_cycles": kw.pop("incomplete_cycles", 3),
                "late_cycles": kw.pop("late_cycles", 7),
            }
            return {"mode": "active", "phase": "return", "stuck": [False, False], "loop": loop, **kw}

        assert 'data-degraded=""' in d._estimate_html({"mode": "idle"})
        ok = d._estimate_html(state())
        assert 'data-degraded="0"' in ok and "ESTIMATE OK" in ok and "joint-space move" in ok
        stuck = d._estimate_html(state(stuck=[False, True]))
        assert 'data-degraded="1"' in stuck and "q2 stuck in friction" in stuck and "q1" not in stuck
        more = d._estimate_html(state(incomplete_cycles=5))
        assert 'data-degraded="1"' in more and "incomplete cycles" in more
        late = d._estimate_html(state(incomplete_cycles=5, late_cycles=9))
        assert "late cycles" in late
        # two seconds later, nothing new: OK again
        d._trust_hist.clear()
        d._trust_seen = {k: v - 2.5 for k, v in d._trust_seen.items()}
        assert 'data-degraded="0"' in d._estimate_html(state(incomplete_cycles=5, late_cycles=9))
    finally:
        d.stop()
