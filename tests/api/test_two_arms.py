"""Two arms (``wam0``, ``wam1``) on one Zenoh network: each daemon on its own bus port and Zenoh port,
wam1's daemon connected to wam0's; a client connected to wam0's daemon only sees and commands both, each
only through its own keys. wam1 publishes every cycle, which shows the ramp cycle by cycle."""

from __future__ import annotations

import itertools
import json
import math
import time
from typing import Any

from tests.api.conftest import Collector
from wamrt.api.client import Client, query
from wamrt.bench.system import LocalSystem, ensure_active


def test_one_network_two_arms_each_commanded_by_its_own_keys(
    arm_a: LocalSystem, arm_b: LocalSystem, client_a: Client, client_b: Client
) -> None:
    assert arm_a.bus_port != arm_b.bus_port and arm_a.zenoh_port != arm_b.zenoh_port
    s = client_a.session  # connected to wam0's daemon only
    col = Collector(s, "wam/*/state")
    try:
        col.wait_for(lambda m: True, timeout=10)
        time.sleep(1.0)
    finally:
        col.close()
    keys = {k for _, k, _ in col.snapshot()}
    assert keys == {"wam/wam0/state", "wam/wam1/state"}, keys
    both = [json.loads(r.ok.payload.to_bytes()) for r in s.get("wam/*/rpc/get", timeout=5) if r.ok]
    assert sorted(m["arm"] for m in both) == ["wam0", "wam1"]
    for arm in ("wam0", "wam1"):
        replies = list(s.get(f"wam/{arm}/rpc/get", timeout=5))
        assert len(replies) == 1 and json.loads(replies[0].ok.payload.to_bytes())["arm"] == arm

    tok = client_a.token
    _, a0 = client_a.call("get")
    _, b0 = query(s, "wam/wam1/rpc/get", None)
    k_new = 333.0 if b0["impedance"]["target"]["K_d"][0][0] != 333.0 else 444.0
    ok, r = query(s, "wam/wam1/rpc/set_impedance", json.dumps({"K_d": [k_new, k_new], "token": tok}).encode())
    assert ok and r["arm"] == "wam1", r
    _, a1 = client_a.call("get")
    _, b1 = client_b.call("get")
    assert b1["impedance"]["target"]["K_d"] == [[k_new, 0.0], [0.0, k_new]]
    assert a1["impedance"]["target"] == a0["impedance"]["target"]
    # ... and the other way round.
    ok, r = client_a.call("set_impedance", {"K_d": [210, 210]})
    assert ok and r["arm"] == "wam0", r
    _, b2 = client_b.call("get")
    assert b2["impedance"]["target"] == b1["impedance"]["target"]
    client_a.call("set_impedance", {"K_d": a0["impedance"]["target"]["K_d"]})
    # The pendant of one emulator moves only its own arm.
    ensure_active(client_b)
    _, a_before = client_a.call("get")
    ok, r = query(s, "wam/wam1/sim/rpc/pendant", json.dumps({"button": "idle", "token": tok}).encode())
    assert ok, r
    t_end = time.monotonic() + 10
    while client_b.call("get")[1]["mode"] == "active" and time.monotonic() < t_end:
        time.sleep(0.05)
    # idle (or a heartbeat fault the loaded machine may have raised meanwhile): no longer active
    assert client_b.call("get")[1]["mode"] in ("idle", "fault")
    a_after = client_a.call("get")[1]
    assert a_after["mode"] == a_before["mode"] or "fault" in (a_before["mode"], a_after["mode"])


def _k(m: dict[str, Any], which: str) -> float:
    return float(m["impedance"][which]["K_d"][0][0])


def _ramp_run(client_b: Client) -> tuple[float, float, dict[str, Any], list[dict[str, Any]]]:
    ensure_active(client_b, timeout=45)
    _, st = client_b.call("get")
    k0 = _k({"impedance": st["impedance"]}, "target")
    k1 = 300.0 if k0 != 300.0 else 400.0
    col = Collector(client_b.session, client_b.keys.state)
    try:
        col.wait_for(lambda m: m["mode"] == "active", timeout=10)
        ok, rep = client_b.call("set_impedance", {"K_d": [k1, k1]})
        assert ok, rep
        col.wait_for(lambda m: m["seq"] > rep["seq"] + 600 or m["mode"] != "active", timeout=10)
    finally:
        col.close()
    return k0, k1, rep, sorted((m for _, _, m in col.snapshot()), key=lambda m: m["seq"])


def test_set_impedance_target_in_state_within_two_cycles_and_effective_ramps(client_b: Client) -> None:
    # A loaded 2-core machine can make the emulated safety puck fault (late heartbeat) mid-ramp; such a
    # run is repeated (the ramp is checked over an uninterrupted active stretch).
    for _attempt in range(4):
        k0, k1, rep, msgs = _ramp_run(client_b)
        if sum(1 for m in msgs if m["seq"] > rep["seq"] and m["mode"] == "active") > 550:
            break
    seq_reply = rep["seq"]
    first_new = next(m for m in msgs if _k(m, "target") == k1)
    # telemetry rate = loop rate: one state per control cycle, so seq counts cycles. ``seq`` in the reply is
    # the daemon's latest snapshot when the reply left (the request is applied at a cycle boundary before).
    assert first_new["seq"] <= seq_reply + 2, (seq_reply, first_new["seq"])
    assert first_new["seq"] >= seq_reply - 25, (seq_reply, first_new["seq"])
    assert all(_k(m, "target") == k0 for m in msgs if m["seq"] < first_new["seq"])
    # Effective value: a first-order ramp from k0 toward k1 in time (time constant ramp_time_s = 0.2 s),
    # advanced by the time the loop actually took between complete readings (``t_cycle``: incomplete cycles
    # and skipped releases included): never ahead of the ideal curve, monotone, and on the target after 6 time
    # constants.
    after = [m for m in msgs if m["seq"] >= first_new["seq"] and m["mode"] == "active"]
    assert len(after) > 300
    tau = 0.2
    # The ramp starts from the last complete reading before the request (an incomplete cycle, whose count
    # ``loop.incomplete_cycles`` went up, does not advance it).
    before = [m for m in msgs if m["seq"] < first_new["seq"]]
    fresh = [
        b
        for a, b in itertools.pairwise(before)
        if b["loop"]["incomplete_cycles"] == a["loop"]["incomplete_cycles"]
    ]
    t_ref = fresh[-1]["t_cycle"]
    prev = None
    for m in after:
        elapsed = m["t_cycle"] - t_ref
        ideal = k1 + (k0 - k1) * math.exp(-elapsed / tau)
        eff = _k(m, "effective")
        assert (eff - ideal) * (k0 - k1) >= -1e-6 * abs(k1 - k0), (elapsed, eff, ideal)  # not ahead
        assert min(k0, k1) - 1e-9 <= eff <= max(k0, k1) + 1e-9
        if prev is not None:
            assert (eff - prev) * (k1 - k0) >= -1e-9  # monotone toward the target
        prev = eff
    # Ramped, not jumped: many samples on the way between 5 % and 95 % of the step (0.2 s x ln 19 = 0.59 s,
    # about 290 at 500 Hz; a jump has none). Counted, not taken from the first sample: a stall of the
    # machine right after the request puts that sample tens of ms down the curve (CI: 46 ms, 21 %).
    on_the_way = [m for m in after if 0.05 < (_k(m, "effective") - k0) / (k1 - k0) < 0.95]
    assert len(on_the_way) > 100, len(on_the_way)
    assert abs(_k(after[-1], "effective") - k1) < 0.02 * abs(k1 - k0), after[-1]["seq"] - first_new["seq"]
