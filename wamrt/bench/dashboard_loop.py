"""``wamrt dashboard-bench --target loop``: the daemon's loop timing with a browser on the dashboard vs
without, as ``wamrt telemetry-bench --target interleaved`` measures publishing: one ``wamrt bench`` run (the
loop at 1 kHz pinned to CPU 0 against the emulator process over udp_multicast, cyclictest beside it), the
process publisher sending ``state`` at the dashboard's 100 Hz, a dashboard process on that Zenoh session,
and a headless Chromium that alternately shows the dashboard and ``about:blank``, ``segment_s`` each.

Per-cycle period errors are pooled per state: "with" counts ``segment_s`` of cycles from the moment the
page has loaded (its "Apply impedance" button is there), so it is the page plotting and rendering, not its
load; "without" counts ``segment_s`` after the blank page is shown. Both states see the same machine within
seconds, so the host's stalls of this VM's vCPUs (which decide a separate run's p99) fall into both.

``browser_cpus``: ``all`` (the default: a browser on the robot's computer is not placed by us, so it runs on
every CPU, the loop's included) or ``others`` (kept off the loop's CPU, as on a host whose loop CPU is
isolated, ``isolcpus=``; here it then shares one CPU with the emulator and cyclictest).
"""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from wamrt.bench.dashboard import (
    CHROMIUM_ARGS,
    LOOP_RATIO_BUDGET,
    LOOP_RESOLUTION_US,
    VIEWPORT,
    chromium_executable,
    loop_unaffected,
)
from wamrt.settings import replace


def _wait_or_kill(proc: subprocess.Popen[Any], grace_s: float) -> None:
    """Wait ``grace_s`` for a child asked to stop, then kill it."""
    try:
        proc.wait(grace_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def toggle_page(url: str, segment_s: float, out: IO[str], stop: Callable[[], bool] = lambda: False) -> None:
    """Open ``url`` in Chromium and switch the page between it and ``about:blank`` every ``segment_s``,
    writing ``begin <state>`` / ``end <state>`` (state ``with`` once the page has loaded, ``without``
    once blank), ``load <s>`` and, on failure, ``error <reason>`` lines to ``out``, until ``stop()``."""
    from playwright.sync_api import sync_playwright

    def say(line: str) -> None:
        out.write(line + "\n")
        out.flush()

    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_executable(), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.set_default_timeout(60_000)
            k = 0
            while not stop():
                state = "with" if k % 2 else "without"
                t_seg = time.monotonic()
                if state == "with":
                    page.goto(url, timeout=90_000)
                    page.get_by_role("button", name="Apply impedance").wait_for(timeout=60_000)
                    say(f"load {time.monotonic() - t_seg:.3f}")
                else:
                    page.goto("about:blank")
                say(f"begin {state}")
                time.sleep(segment_s)
                say(f"end {state}")
                k += 1
            browser.close()
    except Exception as e:
        say(f"error {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")


class BrowserToggler:
    """Runs :func:`toggle_page` in a child process (Playwright's client is busy Python: in the loop's
    process it would contend for the loop's GIL, which a browser on the machine does not) on ``cpus``,
    and turns its begin/end lines into spans of the loop's cycles: ``index()`` read as each line arrives."""

    def __init__(
        self, index: Callable[[], int], url: str, segment_s: float, cpus: set[int] | None = None
    ) -> None:
        self.index = index
        self.cpus = cpus if cpus is not None else set(range(os.cpu_count() or 1))
        self.url = url
        self.segment_s = segment_s
        self.spans: dict[str, list[tuple[int, int]]] = {"with": [], "without": []}
        self.load_s: list[float] = []
        self.error: str | None = None
        self._proc: subprocess.Popen[str] | None = None
        self._reader = threading.Thread(target=self._read, name="browser-toggler", daemon=True)

    def start(self) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "wamrt.bench.dashboard_loop", self.url, str(self.segment_s)],
            stdout=subprocess.PIPE,
            stdin=subprocess.PIPE,
            text=True,
            preexec_fn=lambda: os.sched_setaffinity(0, self.cpus),  # Chromium inherits these CPUs
        )
        self._reader.start()

    def _read(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        begun: dict[str, int] = {}
        for line in self._proc.stdout:
            kind, _, arg = line.strip().partition(" ")
            if kind == "begin":
                begun[arg] = self.index()
            elif kind == "end" and arg in begun:
                self.spans[arg].append((begun.pop(arg), self.index()))
            elif kind == "load":
                self.load_s.append(float(arg))
            elif kind == "error":
                self.error = arg

    def stop(self) -> None:
        proc = self._proc
        if proc is None:
            return
        if proc.stdin is not None:
            with contextlib.suppress(OSError):
                proc.stdin.close()  # the child stops after its current segment
        _wait_or_kill(proc, 30.0)
        self._reader.join(timeout=5.0)


def browser_loop_bench(
    rate_hz: float = 1000.0, duration_s: float = 60.0, segment_s: float = 5.0, browser_cpus: str = "all"
) -> dict[str, Any]:
    """Period error of the loop with the dashboard open in a browser vs a blank page, interleaved."""
    from dashboard.demo import _write_config, free_port, wait_http
    from wamrt.bench.loop import _pcts, run_loop_bench
    from wamrt.bench.telemetry import _attach_publisher, _bench_config, _pooled, _subscriber_report
    from wamrt.config import TelemetrySettings

    cfg, zport = _bench_config()
    cfg = replace(cfg, telemetry=TelemetrySettings(rate_hz=100.0))
    tmp = Path(tempfile.mkdtemp(prefix="wamrt-dash-loop-"))
    client = replace(
        cfg, zenoh=replace(cfg.zenoh, mode="client", listen=(), connect=(f"tcp/127.0.0.1:{zport}",))
    )
    cc = tmp / "client.toml"
    _write_config(client, cc)
    http_port = free_port()
    url = f"http://127.0.0.1:{http_port}"
    holder: dict[str, Any] = {}
    log = (tmp / "dashboard.log").open("wb")

    def attach(daemon: Any) -> None:
        _attach_publisher(daemon, cfg, zport, duration_s, "process", holder)
        holder["dashboard"] = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "wamrt",
                "dashboard",
                "--config",
                str(cc),
                "--port",
                str(http_port),
                "--read-only",
            ],
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
        )
        dash = holder["dashboard"]
        if not wait_http(url, 60.0, alive=lambda: dash.poll() is None):
            raise RuntimeError(f"the dashboard did not start: see {tmp / 'dashboard.log'}")
        every = set(range(os.cpu_count() or 1))
        loop_cpu = daemon.cfg.loop.cpu
        cpus = every - {loop_cpu} if browser_cpus == "others" and len(every) > 1 else every
        toggler = BrowserToggler(lambda: int(daemon.rings.recorded), url, segment_s, cpus)
        holder["toggler"] = toggler
        holder["daemon"] = daemon
        toggler.start()

    try:
        r = run_loop_bench(
            rate_hz=rate_hz, duration_s=duration_s, telemetry_hz=100.0, config=cfg, on_daemon=attach
        )
    finally:
        if "toggler" in holder:
            holder["toggler"].stop()
        if "api" in holder:
            holder["api"].close()
        dash = holder.get("dashboard")
        if dash is not None:
            dash.terminate()
            _wait_or_kill(dash, 10.0)
        log.close()
    sub_report = _subscriber_report(holder, duration_s)
    d, toggler = holder["daemon"], holder["toggler"]
    mask = d.rings.capacity - 1
    result: dict[str, Any] = {
        "rate_hz": rate_hz,
        "duration_s": duration_s,
        "segment_s": segment_s,
        "browser_cpus": sorted(toggler.cpus),
        "loop_cpu": d.cfg.loop.cpu,
    }
    for state in ("without", "with"):
        pe = _pooled(d.rings.period_err_us, mask, toggler.spans[state])
        result[f"period_error_us_{state}"] = _pcts(pe)
        result[f"cycles_{state}"] = len(pe)
        result[f"segments_{state}"] = len(toggler.spans[state])
        result[f"late_fraction_{state}"] = sum(1 for v in pe if v > 50.0) / max(1, len(pe))
    p0, p1 = result["period_error_us_without"]["p99"], result["period_error_us_with"]["p99"]
    result["ratio_p99_with_over_without"] = p1 / p0 if p0 > 0 else float("nan")
    result["page_load_s"] = _pcts(toggler.load_s, ("p50", "max"))
    result["browser_error"] = toggler.error
    result["subscriber"] = sub_report
    result["whole_run"] = {k: r[k] for k in ("cycles", "period_error_us", "compute_us", "overruns")}
    result["cyclictest_us"] = r.get("cyclictest_us")
    result["mode_at_end"], result["fault"] = r["mode_at_end"], r["fault"]
    result["pass"] = bool(
        toggler.error is None
        and result["segments_with"] > 0
        and result["segments_without"] > 0
        and loop_unaffected(p0, p1)
        and r["mode_at_end"] == "active"
    )
    with contextlib.suppress(OSError):
        for f in tmp.iterdir():
            f.unlink()
        tmp.rmdir()
    return result


def format_loop_result(r: dict[str, Any]) -> str:
    w0, w1 = r["period_error_us_without"], r["period_error_us_with"]
    cyc = r.get("cyclictest_us") or {}
    sub = r.get("subscriber") or {}
    err = r.get("browser_error")
    lines = [
        f"dashboard loop bench: loop {r['rate_hz']:.0f} Hz for {r['duration_s']:.0f} s, page open / blank "
        f"alternately every {r['segment_s']:.0f} s ({r['segments_with']} / {r['segments_without']} segments, "
        f"page load p50 {r['page_load_s']['p50']:.1f} s); loop on CPU {r['loop_cpu']}, browser on CPUs "
        f"{r['browser_cpus']}",
        f"  period error p99 with the dashboard open {w1['p99']:.2f} us ({r['cycles_with']} cycles), blank "
        f"{w0['p99']:.2f} us ({r['cycles_without']} cycles): ratio {r['ratio_p99_with_over_without']:.2f} "
        f"(budget <= {LOOP_RATIO_BUDGET}x or within {LOOP_RESOLUTION_US:g} us)",
        f"  late wake-ups (> 50 us): {100 * r['late_fraction_with']:.2f} % open, "
        f"{100 * r['late_fraction_without']:.2f} % blank;  p99.9 {w1['p999']:.1f} / {w0['p999']:.1f} us",
        f"  whole run: period error p99 {r['whole_run']['period_error_us']['p99']:.1f} us, overruns "
        f"{r['whole_run']['overruns']}; cyclictest p99 {cyc.get('p99', float('nan'))} us; state received "
        f"by a subscriber: {sub.get('rate_hz', float('nan')):.1f} Hz, seq gaps {sub.get('seq_gaps', '?')}",
        f"  mode at end {r['mode_at_end']} {r['fault'] or ''}" + (f"  browser: {err}" if err else ""),
        f"  result: {'PASS' if r['pass'] else 'FAIL'}",
    ]
    return "\n".join(lines)


def _stdin_closed() -> bool:
    return bool(select.select([sys.stdin], [], [], 0.0)[0]) and not sys.stdin.read(1)


if __name__ == "__main__":  # the toggler's child process: URL SEGMENT_S; stops when stdin closes
    toggle_page(sys.argv[1], float(sys.argv[2]), sys.stdout, _stdin_closed)
