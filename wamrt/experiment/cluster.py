"""The robustness map's tasks on a Dask distributed cluster (``wamrt experiment --robustness --scheduler``).

``scheduler`` is the address of a running Dask scheduler (``tcp://HOST:8786``: ``dask scheduler`` on one
machine, ``dask worker tcp://HOST:8786 --nworkers N --nthreads 1`` on each of the others), or ``local:N``:
a cluster of N worker processes on this machine for the run, on the loopback interface and without a
dashboard (nothing listens beyond this machine).

Every worker must run the same wamrt as this process: before any task the workers' :func:`code_identity`
(wamrt's version and a digest of its code and data files, and the Python, NumPy and PyBullet versions) is
compared with this process's, and a mismatch is refused. The tasks' results are gathered in task order, so
the map is the same file as with local worker processes.

Dask is optional (``pip install 'wamrt[distributed]'``) and imported only here, only when a scheduler is
given.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import logging
import platform
from collections.abc import Callable, Iterator, Sequence
from importlib.metadata import PackageNotFoundError
from importlib.metadata import version as dist_version
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from distributed import Client

LOCAL_PREFIX = "local:"
"""``local:N``: a loopback cluster of N worker processes for the run."""

CODE_PACKAGES = ("wamrt", "sim_backend")
"""The packages whose files :func:`code_identity` digests: the controllers and the emulated arm."""
CODE_SUFFIXES = (".py", ".json", ".toml", ".urdf")
"""Which of their files: the code and the shipped data (models, networks, scenarios, the URDF)."""

WORKER_WAIT_S = 30.0
"""How long :func:`check_workers` waits for a scheduler's workers (s)."""

T = TypeVar("T")
R = TypeVar("R")


def local_workers(scheduler: str) -> int | None:
    """N of ``local:N`` (ValueError unless a positive integer), None for a scheduler's address."""
    if not scheduler.startswith(LOCAL_PREFIX):
        if not scheduler.strip():
            raise ValueError("the scheduler address is empty (give tcp://HOST:PORT or local:N)")
        return None
    n = scheduler.removeprefix(LOCAL_PREFIX)
    if not n.isdigit() or int(n) < 1:
        raise ValueError(f"scheduler {scheduler!r}: local:N needs a positive number of workers N")
    return int(n)


DISTRIBUTED_MISSING = "a Dask scheduler needs Dask distributed: pip install 'wamrt[distributed]'"


def require_distributed() -> Any:
    """The ``distributed`` module; ValueError (:data:`DISTRIBUTED_MISSING`) when it cannot be imported."""
    try:
        import distributed
    except ImportError as e:
        raise ValueError(f"{DISTRIBUTED_MISSING} ({e})") from None
    return distributed


def _dist(name: str) -> str:
    """The installed version of distribution ``name``, "" when it is not installed."""
    try:
        return dist_version(name)
    except PackageNotFoundError:
        return ""


def code_digest() -> str:
    """SHA-256 over the relative paths and contents of :data:`CODE_PACKAGES`' files (:data:`CODE_SUFFIXES`),
    wherever they are installed: the same for the same code, a checkout's uncommitted changes included
    (the modules compiled with mypyc are builds of the same files and not digested)."""
    h = hashlib.sha256()
    for name in CODE_PACKAGES:
        root = Path(importlib.import_module(name).__file__ or "").parent
        files = sorted(
            p for p in root.rglob("*") if p.suffix in CODE_SUFFIXES and "__pycache__" not in p.parts
        )
        for p in files:
            h.update(f"{name}/{p.relative_to(root).as_posix()}\0".encode())
            h.update(p.read_bytes())
            h.update(b"\0")
    return h.hexdigest()


def code_identity() -> dict[str, str]:
    """What must be the same on every worker for the map to be the same: wamrt's version and
    :func:`code_digest`, and the Python, NumPy and PyBullet versions."""
    return {
        "wamrt": _dist("wamrt"),
        "code": code_digest(),
        "python": platform.python_version(),
        "numpy": _dist("numpy"),
        "pybullet": _dist("pybullet"),
    }


def check_workers(client: Client, wait_for: int = 1) -> int:
    """Wait for ``wait_for`` workers (:data:`WORKER_WAIT_S`), then compare every worker's
    :func:`code_identity` with this process's; return how many workers there are. ValueError naming the
    workers that differ, cannot import wamrt or run more than one thread, or when too few came. Workers
    that join later are not checked."""

    # A local function travels by value (cloudpickle): it runs even where wamrt does not import.
    def probe() -> dict[str, str] | None:
        try:
            from wamrt.experiment.cluster import code_identity
        except ImportError:
            return None
        return code_identity()

    try:
        client.wait_for_workers(wait_for, timeout=WORKER_WAIT_S)
    except TimeoutError:
        raise ValueError(
            f"the Dask scheduler has fewer than {wait_for} workers after {WORKER_WAIT_S:g} s "
            "(start them: dask worker tcp://HOST:8786 --nworkers N --nthreads 1)"
        ) from None
    here = code_identity()
    found: dict[str, Any] = client.run(probe, on_error="return")
    threads: dict[str, int] = client.nthreads()
    bad = []
    for addr, there in sorted(found.items()):
        if threads.get(addr, 1) != 1:
            # One member at a time per process: CPU-bound Python gains nothing from threads, and a member
            # is made and tested as the only PyBullet world of its process.
            bad.append(f"{addr}: {threads[addr]} threads (start workers with --nthreads 1)")
        elif there is None:
            bad.append(f"{addr}: cannot import wamrt.experiment.cluster (wamrt not installed there?)")
        elif isinstance(there, BaseException):
            bad.append(f"{addr}: the check failed ({type(there).__name__}: {there})")
        elif there != here:
            diff = ", ".join(
                f"{k} {_short(there.get(k, ''))} (here {_short(v)})"
                for k, v in here.items()
                if there.get(k) != v
            )
            bad.append(f"{addr}: {diff}")
    if bad:
        raise ValueError(
            "the Dask workers must run the same wamrt as this process, one thread each (install the same "
            "wamrt, Python, NumPy and PyBullet on every worker); differing: " + "; ".join(bad)
        )
    return len(found)


def _short(v: str) -> str:
    """A digest shortened for a message; other values as they are."""
    return v[:12] if len(v) == 64 else v or "none"


@contextlib.contextmanager
def dask_client(scheduler: str) -> Iterator[Client]:
    """A Dask client of ``scheduler`` (see :func:`local_workers`); a ``local:N`` cluster is started for the
    block and closed after it."""
    n = local_workers(scheduler)
    distributed = require_distributed()
    if n is None:
        with distributed.Client(scheduler) as client:
            yield client
        return
    # Loopback only, no dashboard: the project opens no public endpoint by default. The scheduler still
    # serves its health and metrics routes over HTTP; they go on loopback too, at a free port (not 8787).
    with (
        _quiet_local_cluster(),
        distributed.LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


@contextlib.contextmanager
def _quiet_local_cluster() -> Iterator[None]:
    """Dask's INFO lines (its scheduler and nannies starting and stopping, in this process) off the
    command's log for the block, unless the log is at DEBUG."""
    log = logging.getLogger("distributed")
    level = log.level
    if logging.getLogger().getEffectiveLevel() > logging.DEBUG:
        log.setLevel(logging.WARNING)
    try:
        yield
    finally:
        log.setLevel(level)


def map_in_order(
    scheduler: str,
    fn: Callable[[T], R],
    tasks: Sequence[T],
    progress: Callable[[int, int], None] | None = None,
) -> list[R]:
    """``[fn(t) for t in tasks]`` on the cluster of ``scheduler``, after :func:`check_workers`: every task
    submitted at once, ``progress(done, total)`` as each one completes, the results in task order."""
    distributed = require_distributed()
    with dask_client(scheduler) as client:
        check_workers(client, local_workers(scheduler) or 1)
        futures = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        for done, f in enumerate(distributed.as_completed(futures), start=1):
            results[index[f.key]] = f.result()
            if progress is not None:
                progress(done, len(tasks))
    return results
