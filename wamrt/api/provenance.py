"""What produced a file: the wamrt version, the git commit of the checkout, the command line, the date and
the host (``wamrt record`` writes them into its MCAP metadata)."""

from __future__ import annotations

import datetime
import importlib.metadata
import platform
import shlex
import socket
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path

import wamrt

UNKNOWN = "unknown"
_GIT_TIMEOUT_S = 5.0


def wamrt_version() -> str:
    """The installed distribution's version (``importlib.metadata``), or ``unknown``."""
    try:
        return importlib.metadata.version("wamrt")
    except importlib.metadata.PackageNotFoundError:
        return UNKNOWN


def _git(package_dir: Path, *args: str) -> str | None:
    try:
        r = subprocess.run(
            ["git", "-C", str(package_dir), *args],
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def git_state(package_dir: Path | None = None) -> tuple[str, str]:
    """(commit, dirty) of the checkout the ``wamrt`` package is imported from: ``git rev-parse HEAD`` and
    ``"true"``/``"false"`` for tracked files changed since. ``("unknown", "unknown")`` when git is missing
    or the package is not the one of a checkout (an installed copy inside some other repository)."""
    pkg = (package_dir or Path(wamrt.__file__).parent).resolve()
    top = _git(pkg, "rev-parse", "--show-toplevel")
    if top is None or (Path(top) / pkg.name).resolve() != pkg:
        return UNKNOWN, UNKNOWN
    commit = _git(pkg, "rev-parse", "HEAD")
    if commit is None:
        return UNKNOWN, UNKNOWN
    status = _git(pkg, "status", "--porcelain", "--untracked-files=no")
    dirty = UNKNOWN if status is None else str(bool(status)).lower()
    return commit, dirty


def provenance(argv: Sequence[str] | None = None) -> dict[str, str]:
    """``version``, ``commit``, ``git_dirty``, ``command`` (``argv``, default ``sys.argv``, shell-quoted),
    ``date`` (UTC, ISO 8601), ``hostname``, ``python``."""
    commit, dirty = git_state()
    return {
        "version": wamrt_version(),
        "commit": commit,
        "git_dirty": dirty,
        "command": shlex.join(sys.argv if argv is None else argv),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "hostname": socket.gethostname(),
        "python": platform.python_version(),
    }
