"""Real-time process settings: SCHED_FIFO priority, mlockall and CPU affinity.

Each is attempted and, when not permitted, reported as a warning string rather than a failure: the loop
still runs, only with weaker guarantees.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import struct
import sys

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


def keep_off_cpu(cpu: int) -> tuple[set[int], str | None]:
    """Move the calling thread off ``cpu`` (the loop's): threads and processes it creates afterwards (the
    Zenoh runtime, the telemetry publisher, helpers) inherit that and leave the loop's CPU to the loop.

    Returns (the previous affinity, to restore; a warning or None). Nothing is changed when ``cpu`` < 0,
    or when ``cpu`` is the only CPU this process may use.
    """
    before = os.sched_getaffinity(0)
    if cpu < 0:
        return before, None
    others = before - {cpu}
    if not others:
        return before, f"CPU {cpu} is the only one available: the loop shares it with every other thread"
    try:
        os.sched_setaffinity(0, others)
    except OSError as e:
        return before, f"could not keep other threads off CPU {cpu} ({e})"
    return before, None


HELPER_NICE = -10
"""Nice value of the daemon's threads other than the loop (the Zenoh runtime, RPC workers, telemetry)."""


def raise_helper_priority(nice: int = HELPER_NICE) -> str | None:
    """Give the calling thread, and the threads it creates afterwards, nice ``nice`` (a warning if refused).

    Why: the loop thread shares the GIL with them. A helper that holds it when the kernel preempts it for
    an ordinary process (a browser, say) keeps the SCHED_FIFO loop waiting until it runs again; at a high
    CFS weight it runs again at once, and is rarely preempted at all. They are idle almost all the time, so
    the weight costs the rest of the machine nothing.
    """
    try:
        if os.getpriority(os.PRIO_PROCESS, 0) > nice:
            os.setpriority(os.PRIO_PROCESS, 0, nice)
    except OSError as e:
        return f"could not raise the helper threads' priority to nice {nice} ({e})"
    return None


_latency_fd: int | None = None


def hold_cpu_latency(max_us: int = 0) -> str | None:
    """Ask the kernel (PM QoS, ``/dev/cpu_dma_latency``) to keep CPU wake-up latency at most ``max_us``
    for as long as this process lives, as cyclictest does: with 0 an idle CPU polls instead of halting, so
    the loop wakes on a warm CPU. Returns a warning when not permitted (None when applied)."""
    global _latency_fd
    if _latency_fd is not None:
        return None
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
        os.write(fd, struct.pack("i", max_us))
    except OSError as e:
        return f"/dev/cpu_dma_latency not set ({e}); idle CPUs may sleep deeply"
    _latency_fd = fd  # kept open: closing it drops the request
    return None


def set_gil_switch_interval(seconds: float = 1e-4) -> None:
    """A thread waiting for the GIL (the loop, after a sleep or a socket call) gets it back within about
    ``seconds`` instead of CPython's default 5 ms while another thread runs Python code."""
    sys.setswitchinterval(seconds)


def scheduler_name() -> str:
    policy = os.sched_getscheduler(0)
    return {os.SCHED_FIFO: "SCHED_FIFO", os.SCHED_RR: "SCHED_RR"}.get(policy, "SCHED_OTHER")


def prepare_loop_thread(priority: int, cpu: int) -> list[str]:
    """Everything the loop thread asks for itself before its first cycle: SCHED_FIFO ``priority`` on
    ``cpu`` (-1: any) with memory locked, a short GIL switch interval, the CPU wake-up latency held at 0.
    Returns the warnings of what was not permitted."""
    warnings = apply_realtime(priority, cpu)
    set_gil_switch_interval(1e-4)
    w = hold_cpu_latency(0)
    if w is not None:
        warnings.append(w)
    return warnings


def freeze_heap() -> None:
    """Move everything allocated so far (modules, models, the bus) out of the collector's reach and stop
    automatic collections: a full collection stalls every thread for tens of milliseconds. What the loop
    allocates is acyclic tuples freed by reference counting (docs/design.md, "The loop and the garbage
    collector")."""
    import gc

    gc.collect()
    gc.freeze()
    gc.disable()
