"""The API's helper processes (the daemon's and the emulator's publishers): started with their options as
one JSON line on stdin, ready once they print ``ready``."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
from collections.abc import Mapping
from typing import Any


def spawn_ready(
    module: str, arg: str, opts: Mapping[str, Any], timeout: float
) -> tuple[subprocess.Popen[str], bool]:
    """Start ``python -m module arg``, write ``opts`` to its stdin and wait up to ``timeout`` s for its
    ``ready`` line. Returns the process and whether it said ``ready`` (the caller decides what a silent
    one means: it is left running)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", module, arg], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True
    )
    assert proc.stdin is not None and proc.stdout is not None
    proc.stdin.write(json.dumps(opts) + "\n")
    proc.stdin.close()
    out = proc.stdout
    ready: list[str] = []
    t = threading.Thread(target=lambda: ready.append(out.readline()), daemon=True)
    t.start()
    t.join(timeout)
    return proc, bool(ready) and ready[0].strip() == "ready"
