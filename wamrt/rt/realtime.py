"""Real-time process settings: SCHED_FIFO priority, mlockall and CPU affinity.

Each is attempted and, when not permitted, reported as a warning string rather than a failure: the loop
still runs, only with weaker guarantees.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os

MCL_CURRENT = 1
MCL_FUTURE = 2


def apply_realtime(priority: int, cpu: int = -1, lock_memory: bool = True) -> list[str]:
    """Make the calling thread real-time. Returns warnings (empty when everything was applied)."""
    warnings: list[str] = []
    if priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        except (PermissionError, OSError, AttributeError) as e:
            warnings.append(f"SCHED_FIFO priority {priority} not permitted ({e}); running SCHED_OTHER")
    if cpu >= 0:
        try:
            os.sched_setaffinity(0, {cpu})
        except (OSError, ValueError) as e:
            warnings.append(f"CPU affinity {cpu} not applied ({e})")
    if lock_memory:
        name = ctypes.util.find_library("c") or "libc.so.6"
        try:
            libc = ctypes.CDLL(name, use_errno=True)
            if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
                err = ctypes.get_errno()
                warnings.append(f"mlockall failed ({os.strerror(err)}); memory may be paged")
        except OSError as e:
            warnings.append(f"mlockall unavailable ({e})")
    return warnings


def scheduler_name() -> str:
    policy = os.sched_getscheduler(0)
    return {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy, "SCHED_OTHER")
