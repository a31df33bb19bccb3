"""Telemetry benchmarks (``wamrt telemetry-bench``).

- ``rate``: emulator and daemon as processes; this process subscribes to ``wam/<arm>/state`` for
  ``duration`` s and reports the received rate against the configured one, ``seq`` gaps (dropped
  snapshots), duplicates and the delivery latency (receive time - ``t``, both CLOCK_MONOTONIC).
- ``loop``: ``run_loop_bench`` twice in one command: telemetry off (no publisher, 1 Hz snapshots drained
  in-process) and telemetry at the loop rate published on Zenoh to a subscriber process; prints the
  period-error p99 of both and their ratio.
- ``interleaved``: one run with the publisher and a subscriber attached throughout, publishing switched
  between the loop rate and off every ``segment`` s; period-error percentiles pooled per state. Separate
  runs see different machines (on this VM a run's p99 is ~0.1 us or ~70 us depending on how many host
  stalls of the vCPU it catches); alternating within seconds gives both states the same machine.
"""

from __future__ import annotations

import argparse
import functools
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

from wamrt.rt.handoff import DropOldestQueue
from wamrt.stats import percentile_sorted


class StateCounter:
    """Counts ``state`` messages: rate, seq gaps, duplicates, latency. Safe to feed from a Zenoh callback
    (cheap; JSON parsing only)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.n = 0
        self.first_seq: int | None = None
        self.last_seq: int | None = None
        self.gaps = 0
        self.missing = 0
        self.duplicates_or_reordered = 0
        self.t_first: float | None = None
        self.t_last: float | None = None
        self.latencies: list[float] = []
        self.messages: list[dict[str, Any]] = []
        self.keep = False

    def feed(self, payload: bytes) -> None:
        now = time.monotonic()
        msg = json.loads(payload)
        seq = int(msg["seq"])
        with self.lock:
            self.n += 1
            if self.keep:
                self.messages.append(msg)
            if self.first_seq is None:
                self.first_seq = seq
                self.t_first = now
            elif self.last_seq is not None:
                if seq > self.last_seq + 1:
                    self.gaps += 1
                    self.missing += seq - self.last_seq - 1
                elif seq <= self.last_seq:
                    self.duplicates_or_reordered += 1
            self.last_seq = seq if self.last_seq is None else max(seq, self.last_seq)
            self.t_last = now
            self.latencies.append((now - float(msg["t"])) * 1e3)

    def reset(self) -> None:
        with self.lock:
            self.__init__()  # type: ignore[misc]

    def report(self, expected_hz: float | None = None) -> dict[str, Any]:
        with self.lock:
            span = (self.t_last or 0.0) - (self.t_first or 0.0)
            seq_span = (self.last_seq or 0) - (self.first_seq or 0)
            rate = (self.n - 1) / span if self.n > 1 and span > 0 else 0.0
            lat = sorted(self.latencies)
            out: dict[str, Any] = {
                "messages": self.n,
                "seconds": span,
                "rate_hz": rate,
                "seq_first": self.first_seq,
                "seq_last": self.last_seq,
                "seq_span": seq_span,
                "seq_gaps": self.gaps,
                "seq_missing": self.missing,
                "duplicates_or_reordered": self.duplicates_or_reordered,
                "accounted": self.n - self.duplicates_or_reordered + self.missing == seq_span + 1,
                "latency_ms": {
                    "p50": percentile_sorted(lat, 0.5) if lat else None,
                    "p99": percentile_sorted(lat, 0.99) if lat else None,
                    "max": lat[-1] if lat else None,
                },
            }
            if expected_hz:
                out["expected_hz"] = expected_hz
                out["rate_error"] = rate / expected_hz - 1.0
            return out


def rate_bench(
    duration_s: float = 30.0, telemetry_hz: float = 100.0, loop_rate_hz: float = 500.0
) -> dict[str, Any]:
    from wamrt.api.client import Client
    from wamrt.bench.system import LocalSystem, ensure_active

    with tempfile.TemporaryDirectory(prefix="wamrt-tbench-") as d:
        sys_ = LocalSystem(Path(d), loop_rate_hz=loop_rate_hz, telemetry_hz=telemetry_hz).start()
        try:
            with Client(sys_.cfg) as c:
                sys_.wait_ready(c)
                status = ensure_active(c)
                counter = StateCounter()
                sub = c.session.declare_subscriber(c.keys.state, lambda s: counter.feed(s.payload.to_bytes()))
                time.sleep(1.0)
                counter.reset()
                time.sleep(duration_s)
                sub.undeclare()
                _, end = c.call("get")
                out = counter.report(telemetry_hz)
                out.update(loop_rate_hz=loop_rate_hz, mode_at_start=status["mode"], mode_at_end=end["mode"])
                out["fault_at_end"] = end.get("fault")
                return out
        finally:
            sys_.close()


class _OwnedQueue(DropOldestQueue[Any]):
    """The telemetry/events queue handed to the publisher during ``loop`` benches: other readers (the
    loop bench's own drain thread) get nothing, so every snapshot goes through Zenoh."""

    def __init__(self, maxlen: int) -> None:
        super().__init__(maxlen)
        self.owner: int | None = None

    def get_all(self, timeout: float) -> list[Any]:
        if self.owner is not None and threading.get_ident() != self.owner:
            if timeout > 0:
                time.sleep(timeout)
            return []
        return super().get_all(timeout)


def _bench_config() -> tuple[Any, int]:
    """The default configuration with the daemon's Zenoh session on a free loopback port (arm ``bench``)."""
    from wamrt.config import ZenohSettings, load_config
    from wamrt.ports import free_tcp_port
    from wamrt.settings import replace

    port = free_tcp_port()
    cfg = load_config(None)
    return replace(cfg, zenoh=ZenohSettings(listen=(f"tcp/127.0.0.1:{port}",), arm="bench")), port


def _attach_publisher(
    daemon: Any, cfg: Any, port: int, duration_s: float, kind: str | None, holder: dict[str, Any]
) -> None:
    """Give the running daemon a ``DaemonApi`` (publisher ``kind``) that alone reads its queues, and start a
    subscriber process counting ``state`` for ``duration_s``; both go into ``holder`` (``api``, ``sub``)."""
    from wamrt.api.daemon_api import DaemonApi

    daemon.telemetry = _OwnedQueue(256)
    daemon.events = _OwnedQueue(256)
    api = DaemonApi(daemon, cfg, publisher=kind)
    if isinstance(daemon.telemetry, _OwnedQueue):  # "thread"; "process" put its ring there
        daemon.telemetry.owner = api.thread_ident
    daemon.events.owner = api.thread_ident
    holder["api"] = api
    sub_args = ["--endpoint", f"tcp/127.0.0.1:{port}", "--key", "wam/bench/state"]
    holder["sub"] = subprocess.Popen(
        [sys.executable, "-m", "wamrt.bench.telemetry", *sub_args, "--duration", str(duration_s)],
        stdout=subprocess.PIPE,
        text=True,
    )
    time.sleep(1.0)  # the subscriber connects


def _subscriber_report(holder: dict[str, Any], duration_s: float) -> dict[str, Any] | None:
    """The subscriber process's JSON report (None if it was not started or printed none)."""
    sub = holder.get("sub")
    if sub is None:
        return None
    out, _ = sub.communicate(timeout=duration_s + 30)
    try:
        report: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None
    return report


def loop_impact_bench(
    rate_hz: float = 1000.0, duration_s: float = 20.0, repeat: int = 1, publisher: str | None = None
) -> dict[str, Any]:
    """Period-error p99 with telemetry off vs published at the loop rate, in one command. ``publisher``:
    ``DaemonApi``'s (``process`` | ``thread``; None: its default); ``both``: each repeat runs off, thread
    and process (interleaved, so that both see the same machine load), reported as ``..._on_thread``,
    ``..._on_process`` (``..._on``: the default publisher)."""
    from wamrt.api.daemon_api import DEFAULT_PUBLISHER
    from wamrt.bench.loop import run_loop_bench

    runs: list[dict[str, Any]] = []
    kinds = ["thread", "process"] if publisher == "both" else [publisher]
    for i in range(repeat):
        for mode, kind in [("off", None), *(("on", k) for k in kinds)]:
            cfg, port = _bench_config()
            holder: dict[str, Any] = {}
            attach = functools.partial(
                _attach_publisher, cfg=cfg, port=port, duration_s=duration_s, kind=kind, holder=holder
            )
            if mode == "off":
                r = run_loop_bench(rate_hz=rate_hz, duration_s=duration_s, telemetry_hz=1.0, config=cfg)
            else:
                r = run_loop_bench(
                    rate_hz=rate_hz, duration_s=duration_s, telemetry_hz=rate_hz, config=cfg, on_daemon=attach
                )
                api = holder.get("api")
                if api is not None:
                    api.close()
                    r["published"] = api.published
                    r["publisher"] = api.publisher
                    r["state_dropped"] = api.state_dropped if api.publisher == "thread" else None
                r["subscriber"] = _subscriber_report(holder, duration_s)
            runs.append({"run": i, "telemetry": mode, **r})
    off = [r["period_error_us"]["p99"] for r in runs if r["telemetry"] == "off"]
    p_off = statistics.median(off)
    default = DEFAULT_PUBLISHER if publisher in (None, "both") else publisher
    per_kind: dict[str, Any] = {}
    for k in {r.get("publisher") for r in runs if r["telemetry"] == "on"}:
        on = [r["period_error_us"]["p99"] for r in runs if r["telemetry"] == "on" and r.get("publisher") == k]
        per_kind[f"period_error_us_p99_on_{k}"] = statistics.median(on)
        per_kind[f"ratio_on_{k}_over_off"] = statistics.median(on) / p_off if p_off > 0 else float("nan")
    on = [
        r["period_error_us"]["p99"] for r in runs if r["telemetry"] == "on" and r.get("publisher") == default
    ]
    on = on or [r["period_error_us"]["p99"] for r in runs if r["telemetry"] == "on"]
    p_on = statistics.median(on)
    return {
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "repeat": repeat,
        "period_error_us_p99_off": p_off,
        "period_error_us_p99_on": p_on,
        "ratio_on_over_off": p_on / p_off if p_off > 0 else float("nan"),
        **dict(sorted(per_kind.items())),
        "runs": [
            {
                "telemetry": r["telemetry"],
                "period_error_us": r["period_error_us"],
                "compute_us": r["compute_us"],
                "overruns": r["overruns"],
                "off_p99_same_repeat": next(
                    (
                        o["period_error_us"]["p99"]
                        for o in runs
                        if o["run"] == r["run"] and o["telemetry"] == "off"
                    ),
                    None,
                ),
                "cycles": r["cycles"],
                "mode_at_end": r["mode_at_end"],
                "publisher": r.get("publisher"),
                "published": r.get("published"),
                "subscriber": r.get("subscriber"),
                "cyclictest_us": r.get("cyclictest_us"),
            }
            for r in runs
        ],
    }


OFF_DECIMATION = 1 << 60
"""A snapshot decimation that never comes round: publishing off."""


def _pooled(ring: Any, mask: int, spans: list[tuple[int, int]]) -> list[float]:
    return [ring[i & mask] for i0, i1 in spans for i in range(i0, i1)]


def interleaved_impact_bench(
    rate_hz: float = 1000.0, duration_s: float = 60.0, segment_s: float = 1.0
) -> dict[str, Any]:
    """Period error with state published at the loop rate vs not published, alternating every
    ``segment_s`` within one run (the process publisher and a subscriber process stay attached)."""
    from wamrt.bench.loop import _pcts, run_loop_bench

    cfg, port = _bench_config()
    holder: dict[str, Any] = {}
    spans: dict[str, list[tuple[int, int]]] = {"on": [], "off": []}
    stop = threading.Event()

    def toggle(daemon: Any) -> None:
        on = False
        i0 = daemon.rings.recorded
        while not stop.wait(segment_s):
            i1 = daemon.rings.recorded
            spans["on" if on else "off"].append((i0, i1))
            on = not on
            daemon.set_telemetry_decimation(1 if on else OFF_DECIMATION)
            i0 = i1
        daemon.set_telemetry_decimation(OFF_DECIMATION)

    def attach(daemon: Any) -> None:
        daemon.set_telemetry_decimation(OFF_DECIMATION)
        _attach_publisher(daemon, cfg, port, duration_s, "process", holder)
        holder["daemon"] = daemon
        t = threading.Thread(target=toggle, args=(daemon,), daemon=True)
        t.start()
        holder["toggler"] = t

    try:
        r = run_loop_bench(rate_hz=rate_hz, duration_s=duration_s, config=cfg, on_daemon=attach)
    finally:
        stop.set()
        if "toggler" in holder:
            holder["toggler"].join(timeout=2.0 * segment_s)
        if "api" in holder:
            holder["api"].close()
    sub_report = _subscriber_report(holder, duration_s)
    d = holder["daemon"]
    mask = d.rings.capacity - 1
    result: dict[str, Any] = {"rate_hz": rate_hz, "duration_s": duration_s, "segment_s": segment_s}
    for state in ("off", "on"):
        pe = _pooled(d.rings.period_err_us, mask, spans[state])
        result[f"period_error_us_{state}"] = _pcts(pe)
        result[f"cycles_{state}"] = len(pe)
        result[f"late_fraction_{state}"] = sum(1 for v in pe if v > 50.0) / max(1, len(pe))
    p_off = result["period_error_us_off"]["p99"]
    p_on = result["period_error_us_on"]["p99"]
    result["ratio_p99_on_over_off"] = p_on / p_off if p_off > 0 else float("nan")
    result["published"] = holder["api"].published if "api" in holder else None
    result["subscriber"] = sub_report
    result["whole_run"] = {k: r[k] for k in ("cycles", "period_error_us", "compute_us", "overruns")}
    result["cyclictest_us"] = r.get("cyclictest_us")
    result["mode_at_end"], result["fault"] = r["mode_at_end"], r["fault"]
    return result


def _subscriber_main(argv: list[str] | None = None) -> int:
    """``python -m wamrt.bench.telemetry --endpoint E --key K --duration S``: count state messages, print
    JSON."""
    import zenoh

    ap = argparse.ArgumentParser()
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--key", required=True)
    ap.add_argument("--duration", type=float, required=True)
    a = ap.parse_args(argv)
    zc = zenoh.Config()
    zc.insert_json5("mode", '"peer"')
    zc.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    zc.insert_json5("connect/endpoints", json.dumps([a.endpoint]))
    zc.insert_json5("scouting/multicast/enabled", "false")
    counter = StateCounter()
    with zenoh.open(zc) as s:
        sub = s.declare_subscriber(a.key, lambda smp: counter.feed(smp.payload.to_bytes()))
        time.sleep(a.duration)
        sub.undeclare()
    print(json.dumps(counter.report()))
    return 0


if __name__ == "__main__":
    raise SystemExit(_subscriber_main())
