"""``wamrt dashboard-bench`` (also ``python -m wamrt.bench.dashboard``): the dashboard's figures on the real
three-process system (``DemoStack``) with a headless Debian Chromium on the page.

- latency: from a GUI action in the browser (the click on "Apply impedance" after typing a new K_d, or the
  click on a controller in the selector), timed by the page's own event timestamp of the ``pointerdown``
  (``performance.timeOrigin + event.timeStamp``, wall clock), to the first ``wam/<arm>/state`` sample
  carrying the new value, as received by a separate Zenoh subscriber in this process (wall clock, same
  machine). Includes the browser's event handling and websocket send, the dashboard, the Zenoh RPC, the
  daemon's cycle boundary and the wait for the next telemetry sample (up to 1/``[telemetry] rate_hz``).
  Playwright's own dispatch time (actionability checks before the event fires, often hundreds of ms in a
  software-rendered headless browser on a loaded machine) is reported separately, not counted.
  Budget: p95 <= 100 ms.
- dashboard CPU: user + system time of the dashboard process over a window with a browser connected and
  100 Hz telemetry, as a fraction of one core (from /proc). Budget: < 0.5.
- loop timing in the demo (shown, not budgeted): the daemon's published ``loop`` figures
  (``period_error_us_p99``, overruns) over a window without a browser and a window with the browser
  connected and plotting; then with the page alternately closed and open on the dashboard, 5 s each
  (``interleaved_loop``). These are rolling 2 s p99s of an unpinned 500 Hz loop, which host stalls of this
  VM swing between ~0.1 and ~100 us from one window to the next. The budgeted comparison is
  ``--target loop`` (:mod:`wamrt.bench.dashboard_loop`): ``wamrt bench``'s pinned 1 kHz loop, per-cycle period
  errors pooled per state. Budget there: p99 with <= 1.1 x without, or within 1 us (cyclictest's
  resolution; see ``LOOP_RESOLUTION_US``).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import statistics
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from wamrt.settings import replace
from wamrt.stats import percentile

if TYPE_CHECKING:
    from playwright.sync_api import ViewportSize

LATENCY_BUDGET_MS = 100.0
CPU_BUDGET = 0.5
LOOP_RATIO_BUDGET = 1.1
"""Loop period-error p99 with a browser on the dashboard over without (median of the daemon's rolling p99)."""
LOOP_RESOLUTION_US = 1.0
"""Differences below this are below the resolution of the reference (cyclictest reports whole us): a sub-us
p99 is a few polls of the release spin plus one timer interrupt, so a ratio of two such figures is noise."""


def loop_unaffected(without_us: float, with_us: float) -> bool:
    """The budget: with <= 1.1 x without, or no more than the resolution above it."""
    return with_us <= LOOP_RATIO_BUDGET * without_us or with_us - without_us <= LOOP_RESOLUTION_US


CHROMIUM = "/usr/bin/chromium"
VIEWPORT: ViewportSize = {"width": 1600, "height": 1000}
"""The browser window of the benchmarks and the browser tests (CSS px)."""
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]


def chromium_executable() -> str:
    """Debian's Chromium (never a downloaded browser): /usr/bin/chromium, else ``chromium`` on PATH."""
    return CHROMIUM if Path(CHROMIUM).exists() else shutil.which("chromium") or "chromium"


def _summary(values: list[float]) -> dict[str, float]:
    return {
        "n": float(len(values)),
        "p50": percentile(values, 0.5),
        "p95": percentile(values, 0.95),
        "max": max(values) if values else float("nan"),
        "mean": statistics.fmean(values) if values else float("nan"),
    }


def proc_cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process (all its threads)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return (int(fields[11]) + int(fields[12])) / ticks


class StateTap:
    """Every ``state`` sample with its arrival time; ``wait_for(pred)`` returns the arrival time of the
    first sample after ``since`` that satisfies ``pred``."""

    def __init__(self, session: Any, arm: str) -> None:
        self._cond = threading.Condition()
        self.samples: list[tuple[float, dict[str, Any]]] = []
        self._sub = session.declare_subscriber(f"wam/{arm}/state", self._on)

    def _on(self, sample: Any) -> None:
        t = time.time()
        st = json.loads(sample.payload.to_bytes())
        with self._cond:
            self.samples.append((t, st))
            if len(self.samples) > 20000:
                del self.samples[:10000]
            self._cond.notify_all()

    def latest(self) -> dict[str, Any]:
        with self._cond:
            return self.samples[-1][1] if self.samples else {}

    def wait_for(
        self, pred: Callable[[dict[str, Any]], bool], since: float, timeout: float = 5.0
    ) -> float | None:
        t_end = time.time() + timeout
        with self._cond:
            i = 0
            while True:
                while i < len(self.samples):
                    t, st = self.samples[i]
                    i += 1
                    if t >= since and pred(st):
                        return t
                left = t_end - time.time()
                if left <= 0:
                    return None
                self._cond.wait(left)
                # samples may have been trimmed: restart the scan from the newest
                i = min(i, len(self.samples))

    def window(self, t0: float, t1: float) -> list[dict[str, Any]]:
        with self._cond:
            return [st for t, st in self.samples if t0 <= t <= t1]


def _loop_figures(samples: list[dict[str, Any]]) -> dict[str, float]:
    pe = [float(s["loop"]["period_error_us_p99"]) for s in samples if isinstance(s.get("loop"), dict)]
    ov = [int(s["loop"].get("overruns", 0)) for s in samples if isinstance(s.get("loop"), dict)]
    return {
        "samples": float(len(samples)),
        "period_error_us_p99_median": percentile(pe, 0.5),
        "period_error_us_p99_max": max(pe) if pe else float("nan"),
        "overruns": float(ov[-1] - ov[0]) if len(ov) > 1 else 0.0,
    }


def interleaved_loop(
    page: Any, url: str, tap: StateTap, segments: int = 8, segment_s: float = 5.0, settle_s: float = 2.5
) -> dict[str, Any]:
    """The daemon's loop timing with the page alternately closed (``about:blank``) and open on the
    dashboard, ``segment_s`` each, the first ``settle_s`` of each dropped (the page's load, the daemon's 2 s
    rolling p99 window): both states see the same machine within seconds, as ``telemetry-bench --target
    interleaved`` does for telemetry."""
    p99: dict[str, list[float]] = {"without": [], "with": []}
    overruns = {"without": 0, "with": 0}
    for k in range(segments):
        state = "with" if k % 2 else "without"
        if state == "with":
            page.goto(url, timeout=90_000)
            page.get_by_role("button", name="Apply impedance").wait_for(timeout=60_000)
        else:
            page.goto("about:blank")
        t0 = time.time()
        time.sleep(segment_s)
        samples = [s for s in tap.window(t0 + settle_s, time.time()) if isinstance(s.get("loop"), dict)]
        p99[state] += [float(s["loop"]["period_error_us_p99"]) for s in samples]
        ov = [int(s["loop"].get("overruns", 0)) for s in samples]
        overruns[state] += ov[-1] - ov[0] if len(ov) > 1 else 0
    out: dict[str, Any] = {"segments": segments, "segment_s": segment_s}
    for state in ("without", "with"):
        out[f"period_error_us_p99_median_{state}"] = percentile(p99[state], 0.5)
        out[f"period_error_us_p99_max_{state}"] = max(p99[state]) if p99[state] else float("nan")
        out[f"overruns_{state}"] = overruns[state]
    base, with_ = out["period_error_us_p99_median_without"], out["period_error_us_p99_median_with"]
    out["ratio_with_over_without"] = with_ / base if base > 0 else float("nan")
    return out


def _kd_target(st: dict[str, Any]) -> float:
    try:
        return float(st["impedance"]["target"]["K_d"][0][0])
    except (KeyError, TypeError, IndexError, ValueError):
        return float("nan")


def _kd_is(value: float) -> Callable[[dict[str, Any]], bool]:
    return lambda s: abs(_kd_target(s) - value) < 1e-6


def _controller_is(name: str) -> Callable[[dict[str, Any]], bool]:
    return lambda s: s.get("controller") == name


# The first event of the gesture (pointerdown): Mantine's Select commits an option on mousedown, before
# ``click`` fires, so timing from ``click`` would miss part of the path.
# ``__wamrtHandled`` is when the page's first handler ran: the gap from the event's timestamp is the
# browser's input delay (its main thread busy rendering), reported apart from the rest of the path.
_CLICK_PROBE = (
    "document.addEventListener('pointerdown', e => { window.__wamrtClick = performance.timeOrigin + "
    "e.timeStamp; window.__wamrtHandled = Date.now(); }, true)"
)


def _last_click_s(page: Any) -> tuple[float, float] | None:
    v = page.evaluate("window.__wamrtClick ? [window.__wamrtClick, window.__wamrtHandled] : null")
    return (float(v[0]) / 1e3, float(v[1]) / 1e3) if v is not None else None


def measure_latency(page: Any, tap: StateTap, trials: int) -> dict[str, Any]:
    """GUI action (DOM click event) -> value in ``state`` (ms), for K_d changes and controller switches."""
    kd_ms: list[float] = []
    ctrl_ms: list[float] = []
    dispatch_ms: list[float] = []
    input_delay_ms: list[float] = []
    handled_ms: list[float] = []
    failures: dict[str, int] = {}

    def fail(kind: str) -> None:
        failures[kind] = failures.get(kind, 0) + 1

    page.evaluate(_CLICK_PROBE)
    kd_box = page.get_by_label("K_d x", exact=True)
    apply = page.get_by_role("button", name="Apply impedance")
    select = page.get_by_label("Controller", exact=True)
    n_ctrl = max(2, trials // 4)
    base = _kd_target(tap.latest()) or 200.0

    def timed_click(locator: Any, pred: Callable[[dict[str, Any]], bool], out: list[float]) -> None:
        if pred(tap.latest()):  # already true (an earlier trial's change arrived late): nothing to time
            fail("already in state before the click")
            return
        try:
            page.evaluate("window.__wamrtClick = null")
            t_before = time.time()
            locator.click()
            clicked = _last_click_s(page)
        except Exception:  # a starved browser: count it, go on
            fail("click failed")
            return
        t1 = tap.wait_for(pred, t_before, 5.0)
        if clicked is None:
            fail("no pointerdown seen by the page")
            return
        if t1 is None:
            st = tap.latest()
            fail(f"not in state within 5 s (mode {st.get('mode')!r} {st.get('fault') or ''})")
            return
        t_clicked, t_handled = clicked
        dispatch_ms.append((t_clicked - t_before) * 1e3)
        input_delay_ms.append((t_handled - t_clicked) * 1e3)
        handled_ms.append((t1 - t_handled) * 1e3)
        out.append((t1 - t_clicked) * 1e3)

    for k in range(trials - n_ctrl):
        value = base + 10.0 * (1 + k % 2)
        try:
            kd_box.fill(f"{value:g}")
            kd_box.press("Enter")
        except Exception:
            fail("typing failed")
            continue
        time.sleep(0.15)  # the typed value reaches the dashboard before the click
        timed_click(apply, _kd_is(value), kd_ms)
        time.sleep(0.1)
    for k in range(n_ctrl):
        name = "id" if k % 2 == 0 else "smc"
        option = page.get_by_role("option", name=name, exact=True)
        try:
            select.click()
            option.wait_for()
        except Exception:
            fail("selector did not open")
            continue
        time.sleep(0.3)  # the list's opening transition
        timed_click(option, _controller_is(name), ctrl_ms)
        time.sleep(0.3)
    with contextlib.suppress(Exception):  # leave the daemon as found
        if tap.latest().get("controller") != "smc":
            select.click()
            page.get_by_role("option", name="smc", exact=True).click()
        kd_box.fill(f"{base:g}")
        kd_box.press("Enter")
        time.sleep(0.15)
        apply.click()
    return {
        "kd_ms": _summary(kd_ms),
        "controller_ms": _summary(ctrl_ms),
        "all_ms": _summary(kd_ms + ctrl_ms),
        "playwright_dispatch_ms": _summary(dispatch_ms),
        "browser_input_delay_ms": _summary(input_delay_ms),
        "handler_to_state_ms": _summary(handled_ms),
        "failures": sum(failures.values()),
        "failure_kinds": failures,
    }


def run_dashboard_bench(
    trials: int = 40, cpu_window_s: float = 10.0, loop_s: float = 10.0, rate_hz: float = 500.0
) -> dict[str, Any]:
    from playwright.sync_api import sync_playwright

    from dashboard.demo import DemoStack, free_port
    from wamrt.config import load_config

    cfg = load_config(None)
    tmp = Path(tempfile.mkdtemp(prefix="wamrt-dash-bench-"))
    cfg = replace(cfg, auth=replace(cfg.auth, token_file=str(tmp / "token")))
    stack = DemoStack(
        cfg, bus="udp_multicast", rate_hz=rate_hz, port=free_port(), zenoh_port=free_port(), workdir=tmp
    )
    result: dict[str, Any] = {
        "rate_hz": rate_hz,
        "telemetry_hz": stack.cfg_client.telemetry.rate_hz,
        "cpu_count": os.cpu_count(),
        "load_avg_1m": os.getloadavg()[0],
    }
    stack.start()
    try:
        if not stack.wait_dashboard(90.0):
            raise RuntimeError(f"the dashboard did not start:\n{stack.log_tail('dashboard')}")
        mode = stack.activate(90.0)
        if mode != "active":
            raise RuntimeError(f"the arm is not active: {mode}")
        tap = StateTap(stack.session, stack.cfg_client.zenoh.arm)
        dash_pid = stack.procs["dashboard"].pid
        time.sleep(2.0)
        # 1. no browser
        c0, w0 = proc_cpu_s(dash_pid), time.time()
        time.sleep(loop_s)
        c1, w1 = proc_cpu_s(dash_pid), time.time()
        result["loop_without_browser"] = _loop_figures(tap.window(w0, w1))
        result["dashboard_cpu_without_browser"] = (c1 - c0) / (w1 - w0)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=chromium_executable(), args=CHROMIUM_ARGS)
            page = browser.new_page(viewport=VIEWPORT)
            page.set_default_timeout(60_000)
            page.goto(stack.url, timeout=90_000)
            page.get_by_role("button", name="Apply impedance").wait_for(timeout=60_000)
            time.sleep(2.0)
            # 2. browser connected, plotting
            c0, w0 = proc_cpu_s(dash_pid), time.time()
            time.sleep(max(cpu_window_s, loop_s))
            c1, w1 = proc_cpu_s(dash_pid), time.time()
            result["loop_with_browser"] = _loop_figures(tap.window(w0, w1))
            result["dashboard_cpu_with_browser"] = (c1 - c0) / (w1 - w0)
            recv = tap.window(w0, w1)
            result["state_rate_hz"] = len(recv) / (w1 - w0)
            # 3. latency
            try:
                result["latency"] = measure_latency(page, tap, trials)
            except Exception:
                shot = Path(tempfile.gettempdir()) / "wamrt-dashboard-bench-failure.png"
                with contextlib.suppress(Exception):
                    page.screenshot(path=str(shot), timeout=10_000)
                print(
                    f"latency trials failed; screenshot {shot}; dashboard log:\n{stack.log_tail('dashboard')}"
                )
                raise
            # 4. loop timing, browser closed / open alternately
            result["loop_interleaved"] = interleaved_loop(page, stack.url, tap)
            browser.close()
    finally:
        result["stop_s"] = stack.stop()
        with contextlib.suppress(OSError):
            for f in tmp.iterdir():
                f.unlink()
            tmp.rmdir()
    lat = result["latency"]["all_ms"]["p95"]
    # The loop figures here are the demo's (500 Hz, unpinned, rolling 2 s p99s): shown, not budgeted. The
    # budgeted comparison is ``--target loop`` (wamrt.bench.dashboard_loop), wamrt bench's per-cycle figures.
    result["pass"] = bool(
        lat <= LATENCY_BUDGET_MS
        and result["dashboard_cpu_with_browser"] < CPU_BUDGET
        and result["latency"]["failures"] == 0
    )
    return result


def format_result(r: dict[str, Any]) -> str:
    lat = r["latency"]
    lines = [
        f"dashboard bench: loop {r['rate_hz']:.0f} Hz, telemetry {r['telemetry_hz']:.0f} Hz, "
        f"{r['cpu_count']} CPUs, load {r['load_avg_1m']:.2f}",
        f"  GUI -> state latency (ms): all p50 {lat['all_ms']['p50']:.1f}  p95 {lat['all_ms']['p95']:.1f}  "
        f"max {lat['all_ms']['max']:.1f}  (n {lat['all_ms']['n']:.0f}, failures {lat['failures']} "
        f"{lat.get('failure_kinds') or ''}; "
        f"budget p95 <= {LATENCY_BUDGET_MS:.0f})",
        f"    K_d apply: p50 {lat['kd_ms']['p50']:.1f}  p95 {lat['kd_ms']['p95']:.1f}   controller switch: "
        f"p50 {lat['controller_ms']['p50']:.1f}  p95 {lat['controller_ms']['p95']:.1f}  (Playwright dispatch "
        f"before the event, not counted: p50 {lat['playwright_dispatch_ms']['p50']:.0f})",
        f"    of which the browser's input delay (event to its first handler, main thread busy): p50 "
        f"{lat['browser_input_delay_ms']['p50']:.1f}  p95 {lat['browser_input_delay_ms']['p95']:.1f}; "
        f"handler -> state: p50 {lat['handler_to_state_ms']['p50']:.1f}  "
        f"p95 {lat['handler_to_state_ms']['p95']:.1f}",
        f"  dashboard CPU (fraction of a core): {r['dashboard_cpu_with_browser']:.3f} with a browser, "
        f"{r['dashboard_cpu_without_browser']:.3f} without (budget < {CPU_BUDGET}); "
        f"state received {r['state_rate_hz']:.1f} Hz",
    ]
    li = r["loop_interleaved"]
    lines.append(
        f"  daemon loop, page closed / open alternately ({li['segments']} x {li['segment_s']:.0f} s): "
        f"period error p99 median {li['period_error_us_p99_median_without']:.1f} / "
        f"{li['period_error_us_p99_median_with']:.1f} us "
        f"(ratio {li['ratio_with_over_without']:.2f}; not budgeted here: see --target loop), overruns "
        f"{li['overruns_without']} / {li['overruns_with']}"
    )
    for key in ("loop_without_browser", "loop_with_browser"):
        f = r[key]
        lines.append(
            f"  daemon loop {key.replace('loop_', '').replace('_', ' ')}: period error p99 "
            f"median {f['period_error_us_p99_median']:.1f} us, max {f['period_error_us_p99_max']:.1f} us, "
            f"overruns {f['overruns']:.0f} ({f['samples']:.0f} samples)"
        )
    lines.append(f"  stop: {r['stop_s']:.2f} s   result: {'PASS' if r['pass'] else 'FAIL'}")
    return "\n".join(lines)


def main() -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=40)
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--loop-duration", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    r = run_dashboard_bench(a.trials, a.duration, a.loop_duration, a.rate)
    print(json.dumps(r, indent=2) if a.json else format_result(r))
    return 0 if r["pass"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
