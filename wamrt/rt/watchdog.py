"""systemd notification: READY=1 once the loop runs, WATCHDOG=1 while it makes progress.

The loop itself never blocks on this: a small thread checks that the loop's cycle counter advances and only
then feeds the watchdog, so a stalled loop stops the feeding and systemd restarts the service. Uses
``$NOTIFY_SOCKET`` directly (datagram to a unix socket); does nothing outside systemd.
"""

from __future__ import annotations

import os
import socket
import threading
from collections.abc import Callable


def notify(message: str) -> bool:
    """Send one sd_notify message; False when not running under systemd."""
    addr = os.environ.get("NOTIFY_SOCKET")
    if not addr:
        return False
    if addr.startswith("@"):
        addr = "\0" + addr[1:]
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM) as s:
            s.connect(addr)
            s.sendall(message.encode())
        return True
    except OSError:
        return False


def watchdog_interval_s() -> float | None:
    """Half of systemd's WatchdogSec (from $WATCHDOG_USEC), or None when no watchdog is configured."""
    usec = os.environ.get("WATCHDOG_USEC")
    if not usec:
        return None
    try:
        return max(0.01, int(usec) / 2e6)
    except ValueError:
        return None


class LoopWatchdog:
    """Feeds systemd's watchdog while ``progress()`` keeps changing."""

    def __init__(self, progress: Callable[[], int]) -> None:
        self.progress = progress
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.fed = 0

    def start(self) -> None:
        interval = watchdog_interval_s()
        notify("READY=1")
        if interval is None:
            return
        self._thread = threading.Thread(target=self._run, args=(interval,), name="watchdog", daemon=True)
        self._thread.start()

    def _run(self, interval: float) -> None:
        last = self.progress()
        while not self._stop.wait(interval):
            now = self.progress()
            if now != last:
                notify("WATCHDOG=1")
                self.fed += 1
            last = now

    def stop(self) -> None:
        notify("STOPPING=1")
        self._stop.set()
