"""``dashboard-bench --target loop``'s browser toggler on a real headless Chromium in its own process: it
alternates the page between the served page and ``about:blank``, each state's span of loop cycles starts
after the page is loaded and lasts one segment, and it stops when asked."""

from __future__ import annotations

import http.server
import itertools
import threading
import time
from typing import Any

import pytest

from tests.browser.conftest import _skip_reason

PAGE = b"<html><body><button>Apply impedance</button></body></html>"


class _Handler(http.server.BaseHTTPRequestHandler):
    def do_GET(self) -> None:
        time.sleep(0.3)  # a page that takes a moment to load: its load is not in the "with" span
        self.send_response(200)
        self.send_header("Content-Type", "text/html")
        self.send_header("Content-Length", str(len(PAGE)))
        self.end_headers()
        self.wfile.write(PAGE)

    def log_message(self, *args: Any) -> None:
        pass


class _Cycles:
    """Stands in for the daemon's cycle counter: advancing at 1 kHz."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def __call__(self) -> int:
        return int((time.monotonic() - self._t0) * 1000.0)


def test_toggler_alternates_and_counts_one_segment_per_state_after_load() -> None:
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    from wamrt.bench.dashboard_loop import BrowserToggler

    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _Handler)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        t = BrowserToggler(_Cycles(), f"http://127.0.0.1:{srv.server_address[1]}", segment_s=1.0)
        t.start()
        t_end = time.monotonic() + 60.0
        while time.monotonic() < t_end and len(t.spans["with"]) < 2:
            time.sleep(0.1)
        t0 = time.monotonic()
        t.stop()
        assert time.monotonic() - t0 < 10.0
        assert t._proc is not None and t._proc.returncode == 0
        assert t.error is None
        assert len(t.spans["with"]) >= 2 and len(t.spans["without"]) >= 2
        spans = sorted(
            [(a, b, "with") for a, b in t.spans["with"]] + [(a, b, "w/o") for a, b in t.spans["without"]]
        )
        states = [s for _, _, s in spans]
        assert all(x != y for x, y in itertools.pairwise(states)), states  # strictly alternating
        for a, b, _ in spans[:-1]:  # the last span may be cut by stop()
            assert 900 <= b - a <= 1500, (a, b)  # one 1 s segment of 1 kHz cycles
        for (_, b0, _), (a1, _, s1) in itertools.pairwise(spans):
            if s1 == "with":  # the page's load (>= 0.3 s here) lies between the spans
                assert a1 - b0 >= 250
        assert min(t.load_s) >= 0.3
    finally:
        srv.shutdown()
