"""Where a stored result came from: the commit, the date, the command and the machine, written into every
results JSON (``summary.json``, the identified set, the network's report) so that a quoted figure can be
traced to the run behind it."""

from __future__ import annotations

import datetime
import os
import platform
import shlex
import subprocess
import sys
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as dist_version
from pathlib import Path
from typing import Any

_ROOT = Path(__file__).resolve().parents[2]
CODE = ("wamrt", "sim_backend", "dashboard", "pyproject.toml")
"""What "dirty" looks at: the code, not the results a regeneration is rewriting."""


def _git(*args: str) -> str:
    try:
        out = subprocess.run(
            ("git", *args), cwd=_ROOT, capture_output=True, text=True, timeout=5.0, check=True
        )
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip()


def _version() -> str:
    try:
        return dist_version("wamrt")
    except PackageNotFoundError:
        return ""


def provenance() -> dict[str, Any]:
    """{commit (the checkout's HEAD, "" outside a git checkout), dirty (uncommitted changes to the tracked
    code, :data:`CODE`), version, date (UTC, ISO 8601), command (this process's argv), machine {host,
    platform, cpus, python}}."""
    commit = _git("rev-parse", "HEAD")
    return {
        "commit": commit,
        "dirty": bool(commit) and bool(_git("status", "--porcelain", "--untracked-files=no", "--", *CODE)),
        "version": _version(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "command": shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "machine": {
            "host": platform.node(),
            "platform": platform.platform(),
            "cpus": os.cpu_count() or 0,
            "python": platform.python_version(),
        },
    }
