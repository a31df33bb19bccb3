"""The state publishers without an arm: the shared-memory ring (round trip, overwrite and torn-record
detection across processes) and ``DaemonApi`` with both publishers, whose messages must be byte-for-byte
the reference formatting (``dumps(state_message(...))``)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import threading
import time
from array import array
from pathlib import Path
from typing import Any

import pytest

from wamrt.api import payloads
from wamrt.api.shm_ring import RECORD, SEQ, RingReader, RingWriter
from wamrt.control.impedance import ImpedanceParams
from wamrt.rt.handoff import DropOldestQueue
from wamrt.settings import replace
from wamrt.wire.state import Snapshot

GAINS = {"L": [1.0, 2.0], "g0": [3.0, math.inf], "cutoff": [5.0]}


def _snap(seq: int, v: float = 0.5, **kw: Any) -> Snapshot:
    p = ImpedanceParams((v, 0.0, 0.0, v), (40.0, 1.0, 1.0, 40.0), (200.0, 0.0, 0.0, math.nan))
    base: dict[str, Any] = dict(
        t=100.0 + seq * 1e-3, seq=seq, mode="active", controller="smc", q=(v, -v), qd_hat=(0.0, 1.0),
        tau=(1.0, -1.0), x=(0.3, 0.4), x_d=(0.3, v), xd_hat=(0.0, 0.0), f_hat=(0.0, math.nan), i_e=(v, v),
        s=(0.0, 0.0), gains={}, imp_effective=p, imp_target=ImpedanceParams(), tank_j=math.nan,
        period_error_us=3.0, compute_us=40.0 + v, overruns=seq // 7, fault="", t_cycle=seq * 2e-3,
        phase="paper", xd_d=(v, 0.0), xdd_d=(0.0, -v), stuck=(seq % 2 == 0, False),
        incomplete_cycles=seq // 3, late_cycles=seq // 5, t_irregular=-math.inf,
        dtau=(0.1, -0.1), payload_change_n=math.nan,
    )  # fmt: skip
    base.update(kw)
    return Snapshot(**base)


def _reference(s: Snapshot, gains: dict[str, Any], p99: float | None, dropped: int) -> bytes:
    return payloads.dumps(payloads.state_message(s, gains, p99, dropped))


def _format(r: Any, p99: float | None, dropped: int) -> bytes:
    return payloads.state_bytes(r, payloads.observer_json(r.gains), p99, dropped)


def test_ring_round_trip_is_byte_for_byte_the_reference() -> None:
    w = RingWriter(64, GAINS)
    r = RingReader(w.name, untrack=False)
    try:
        gains = dict(GAINS)
        snaps = []
        for i in range(1, 41):
            kw: dict[str, Any] = {}
            if i % 10 == 0:
                gains = {"L": [float(i), 2.0], "g0": [3.0, math.inf], "cutoff": [5.0]}
                kw["gains"] = gains
            if i >= 20:  # text changes (fewer than TEXT_SLOTS between two reads)
                fault = 'workspace limit: "é" \\ \n' * (1 + (i >= 30))
                kw.update(mode="fault", fault=fault, controller="gravity")
            s = _snap(i, v=i / 7, **kw)
            w.put(s)
            snaps.append((s, dict(gains)))
        recs = r.read_new()
        assert [x.seq for x in recs] == list(range(1, 41)) and r.dropped == 0
        for rec, (s, g) in zip(recs, snaps, strict=True):
            assert _format(rec, 12.5, 3) == _reference(s, g, 12.5, 3)
        assert r.read_new() == []
        w.set_p99(7.0)
        assert r.p99 == 7.0 and not r.stopped
        w.stop()
        assert r.stopped
    finally:
        r.close()
        w.close()


def test_a_lapped_reader_counts_what_it_lost_and_resumes() -> None:
    w = RingWriter(32)
    r = RingReader(w.name, untrack=False)
    try:
        for i in range(1, 11):
            w.put(_snap(i))
        assert len(r.read_new()) == 10
        for i in range(11, 211):
            w.put(_snap(i))
        recs = r.read_new()
        seqs = [x.seq for x in recs]
        assert seqs == list(range(seqs[0], 211)) and r.dropped == seqs[0] - 11 > 0
        w.put(_snap(211))
        assert [x.seq for x in r.read_new()] == [211]
        # A record being rewritten (seq_begin no longer the one expected) is not taken.
        w.put(_snap(212))
        SEQ.pack_into(w._buf, w._rec_off + (212 % w.slots) * RECORD.size, 212 + w.slots)
        d0 = r.dropped
        assert r.read_new() == [] and r.dropped == d0 + 1
    finally:
        r.close()
        w.close()


_STRESS_READER = """
import sys, time
from wamrt.api.shm_ring import RingReader
r = RingReader(sys.argv[1])
seen = bad = 0
last = 0
t_end = time.monotonic() + 60
while time.monotonic() < t_end:
    for rec in r.read_new():
        seen += 1
        v = rec.seq / 3.0
        if rec.seq <= last or rec.q[0] != v or rec.imp_target.K_d[3] != v or rec.compute_us != 40.0 + v:
            bad += 1
        last = rec.seq
    if r.stopped and r.last_seq < r.next:
        break
print(seen, bad, r.dropped, last)
"""


def test_no_torn_record_is_taken_across_processes() -> None:
    """A writer as fast as it can go into a small ring, a reader process polling without sleeping: every
    record it accepts is whole (all numbers from the same put), and read + dropped account for all."""
    w = RingWriter(16)
    n = 30000
    proc = subprocess.Popen([sys.executable, "-c", _STRESS_READER, w.name], stdout=subprocess.PIPE, text=True)
    try:
        time.sleep(1.0)  # the reader attaches
        for i in range(1, n + 1):
            v = i / 3.0
            w.put(_snap(i, v, q=(v, v), imp_target=ImpedanceParams((v, 0, 0, v), (1, 0, 0, 1), (v, 0, 0, v))))
        w.stop()
        out, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
        w.close()
    seen, bad, dropped, last = map(int, out.split())
    assert bad == 0
    assert seen > 0 and last == n and seen + dropped == n


# -- DaemonApi with both publishers ------------------------------------------------------------------


class FakeDaemon:
    """What DaemonApi reads of a ControlDaemon, without a loop."""

    def __init__(self) -> None:
        self.rate_hz = 1000.0
        self.telemetry: Any = DropOldestQueue(256)
        self.events: Any = DropOldestQueue(256)
        self.seq = 0
        self.cycles = 0

        class _Rings:
            period_err_us = array("d", [1.5] * 1024)
            recorded = 2048

        class _Obs:
            def gains(self) -> dict[str, list[float]]:
                return dict(GAINS)

        class _Estimator:
            observer = _Obs()

        class _Cycle:
            estimator = _Estimator()

        self.rings = _Rings()
        self.cycle = _Cycle()

    def status(self) -> dict[str, Any]:
        return {"mode": "active"}


@pytest.mark.parametrize(
    ("publisher", "sub_mode"), [("thread", "peer"), ("process", "peer"), ("process", "client")]
)
def test_daemon_api_publishes_the_reference_bytes(publisher: str, sub_mode: str, tmp_path: Path) -> None:
    """``sub_mode = "client"``: a Zenoh client of the daemon (the dashboard) gets the publisher process's
    states through the daemon's session too."""
    from wamrt.api.daemon_api import DaemonApi
    from wamrt.api.session import open_session
    from wamrt.config import AuthSettings, ProcessConfig, ZenohSettings
    from wamrt.ports import free_tcp_port

    port = free_tcp_port()
    cfg = ProcessConfig(
        zenoh=ZenohSettings(listen=(f"tcp/127.0.0.1:{port}",), arm="pubtest"),
        auth=AuthSettings(token_file=str(tmp_path / "token")),
    )
    cfg = replace(cfg, telemetry=replace(cfg.telemetry, rate_hz=100.0))
    d = FakeDaemon()
    api = DaemonApi(d, cfg, publisher=publisher)
    d.rings.recorded += 1024  # a second of cycles, 1.5 us period error each: loop.period_error_us_p99 = 1.5
    got: list[bytes] = []
    lock = threading.Lock()
    sub_session = open_session(replace(cfg, zenoh=replace(cfg.zenoh, mode=sub_mode)), "client")
    try:
        assert api.publisher == publisher
        assert (d.telemetry is not api._queue) if publisher == "process" else True

        def on(s: Any) -> None:
            with lock:
                got.append(s.payload.to_bytes())

        sub = sub_session.declare_subscriber("wam/pubtest/state", on)
        # the subscriber is known to the publisher (process: through the daemon's session)
        t_end = time.monotonic() + 30
        seq = 0
        while time.monotonic() < t_end:
            seq += 1
            d.telemetry.put(_snap(seq))
            time.sleep(0.05)
            with lock:
                if got:
                    break
        assert got, "no state arrived"
        time.sleep(0.6)  # the process publisher's p99 is set (4 Hz)
        with lock:
            got.clear()
        snaps = [_snap(seq + i, v=i / 3, gains=GAINS if i % 10 == 0 else {}) for i in range(1, 51)]
        for s in snaps:
            d.telemetry.put(s)
            time.sleep(0.002)
        t_end = time.monotonic() + 20
        while time.monotonic() < t_end:
            with lock:
                if len(got) >= len(snaps):
                    break
            time.sleep(0.05)
        sub.undeclare()
        with lock:
            msgs = list(got)
        assert [json.loads(m)["seq"] for m in msgs] == [s.seq for s in snaps]
        for m, s in zip(msgs, snaps, strict=True):
            assert m == _reference(s, GAINS, 1.5, 0)
        assert api.published >= len(snaps)
    finally:
        sub_session.close()
        api.close()
    if publisher == "process":
        assert d.telemetry is api._queue  # the queue is back
        assert api._proc is not None and api._proc.returncode == 0
