"""The whole system (``DemoStack``: emulator, daemon, dashboard as processes, Zenoh on a private loopback
port, a private bus port and token file) and a headless Debian Chromium page on its dashboard."""

from __future__ import annotations

import importlib.util
import json
import shutil
import threading
import time
from collections import deque
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from wamrt.bench.dashboard import (  # one launch recipe for tests and the benchmarks
    CHROMIUM,
    CHROMIUM_ARGS,
    VIEWPORT,
    chromium_executable,
)
from wamrt.settings import replace


def _skip_reason() -> str | None:
    if not Path(CHROMIUM).exists() and shutil.which("chromium") is None:
        return "Debian chromium is not installed (/usr/bin/chromium)"
    if importlib.util.find_spec("playwright") is None:
        return "playwright (Python) is not installed"
    for mod in ("wamrt.api.daemon_api", "wamrt.api.emulator_api"):
        if importlib.util.find_spec(mod) is None:
            return f"{mod} is not installed yet (the daemon/emulator Zenoh API)"
    return None


class StateWatch:
    """The latest ``wam/<arm>/state`` samples, with their arrival times (monotonic), and the last seconds of
    them to tell a fault that came with a stall of the machine."""

    def __init__(self, session: Any, arm: str) -> None:
        self.latest: dict[str, Any] = {}
        self.history: deque[dict[str, Any]] = deque(maxlen=1000)
        self.count = 0
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(f"wam/{arm}/state", self._on)

    def _on(self, sample: Any) -> None:
        st = json.loads(sample.payload.to_bytes())
        with self._cond:
            self.latest = st
            self.history.append(st)
            self.count += 1
            self._cond.notify_all()

    def fault_after_machine_stall(self) -> bool:
        """The arm is in a fault that came with the machine not running the stack on time: a timing fault,
        or any fault just after the daemon skipped releases or held cycles for late replies."""
        from wamrt.experiment.fidelity import followed_a_stall_of_the_machine

        with self._cond:
            states = list(self.history)
        return followed_a_stall_of_the_machine(states)

    def wait_for(self, pred: Any, timeout: float = 20.0) -> dict[str, Any] | None:
        t_end = time.monotonic() + timeout
        with self._cond:
            while True:
                if self.latest and pred(self.latest):
                    return self.latest
                left = t_end - time.monotonic()
                if left <= 0:
                    return None
                self._cond.wait(left)


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    reason = _skip_reason()
    if reason is not None:
        pytest.skip(reason)
    from dashboard.demo import DemoStack, free_port
    from wamrt.config import ProcessConfig

    tmp = tmp_path_factory.mktemp("demo")
    cfg = ProcessConfig()
    cfg = replace(cfg, auth=replace(cfg.auth, token_file=str(tmp / "token")))
    s = DemoStack(cfg, bus="udp_multicast", port=free_port(), zenoh_port=free_port(), workdir=tmp)
    s.start()
    try:
        assert s.wait_dashboard(90.0), f"dashboard did not come up:\n{s.log_tail('dashboard')}"
        mode = s.activate(90.0)
        assert mode == "active", f"arm not active: {mode}\n{s.log_tail('daemon')}\n{s.log_tail('emulator')}"
        s.watch = StateWatch(s.session, s.cfg_client.zenoh.arm)
        yield s
    finally:
        took = s.stop()
        assert took < 2.5, f"stopping took {took:.2f} s"


@pytest.fixture(scope="module")
def page(stack: Any) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    # No extra niceness for the browser: the daemon's loop and the emulator run SCHED_FIFO (when
    # permitted), and a niced browser starves on a machine loaded by other work.
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_executable(), args=CHROMIUM_ARGS)
        ctx = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
        pg = ctx.new_page()
        pg.set_default_timeout(60_000)
        pg.goto(stack.url, timeout=60_000)
        pg.get_by_role("button", name="Apply impedance").wait_for(timeout=60_000)
        yield pg
        browser.close()
