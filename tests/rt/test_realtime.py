"""Real-time settings that must work without privileges: keeping other threads off the loop's CPU."""

from __future__ import annotations

import os
import threading

import pytest

from wamrt.rt.realtime import keep_off_cpu


def test_keep_off_cpu_moves_this_thread_and_what_it_starts() -> None:
    before = os.sched_getaffinity(0)
    if len(before) < 2:
        pytest.skip("needs two CPUs")
    cpu = min(before)
    try:
        saved, warning = keep_off_cpu(cpu)
        assert warning is None and saved == before
        assert os.sched_getaffinity(0) == before - {cpu}
        seen: list[set[int]] = []
        t = threading.Thread(target=lambda: seen.append(os.sched_getaffinity(0)))
        t.start()
        t.join()
        assert seen == [before - {cpu}]  # inherited by a thread created afterwards
    finally:
        os.sched_setaffinity(0, before)


def test_keep_off_cpu_leaves_the_only_cpu_and_no_cpu_alone() -> None:
    before = os.sched_getaffinity(0)
    saved, warning = keep_off_cpu(-1)
    assert warning is None and saved == before and os.sched_getaffinity(0) == before
    only = min(before)
    try:
        os.sched_setaffinity(0, {only})
        _, warning = keep_off_cpu(only)
        assert warning is not None and "only one" in warning
        assert os.sched_getaffinity(0) == {only}
    finally:
        os.sched_setaffinity(0, before)


def test_raise_helper_priority_applies_to_the_thread_and_what_it_starts() -> None:
    from wamrt.rt.realtime import raise_helper_priority

    out: dict[str, object] = {}

    def helper() -> None:  # a thread of its own: the test process's threads keep their priority
        out["warning"] = raise_helper_priority(-5)
        out["nice"] = os.getpriority(os.PRIO_PROCESS, 0)
        child: list[int] = []
        t = threading.Thread(target=lambda: child.append(os.getpriority(os.PRIO_PROCESS, 0)))
        t.start()
        t.join()
        out["child"] = child[0]
        out["again"] = raise_helper_priority(0)  # never lowers a priority already higher
        out["nice_after"] = os.getpriority(os.PRIO_PROCESS, 0)

    base = os.getpriority(os.PRIO_PROCESS, 0)
    t = threading.Thread(target=helper)
    t.start()
    t.join()
    assert os.getpriority(os.PRIO_PROCESS, 0) == base
    if out["warning"] is not None:  # without CAP_SYS_NICE: a clear warning, nothing changed
        assert "nice -5" in str(out["warning"]) and out["nice"] == base
        return
    assert out["nice"] == -5 and out["child"] == -5
    assert out["again"] is None and out["nice_after"] == -5


def test_apply_realtime_makes_only_the_calling_thread_fifo() -> None:
    """What systemd/wamrt-daemon.service relies on (no process-wide CPUSchedulingPolicy=): the loop
    thread's own call gives SCHED_FIFO to that thread alone; the thread that started it, and threads
    created elsewhere, stay SCHED_OTHER."""
    from wamrt.rt.realtime import apply_realtime

    out: dict[str, object] = {}
    other_policy: list[int] = []
    started = threading.Event()
    finish = threading.Event()

    def bystander() -> None:  # a helper that already exists, like the Zenoh runtime's threads
        started.set()
        finish.wait(5.0)
        other_policy.append(os.sched_getscheduler(0))

    def loop() -> None:
        out["warnings"] = apply_realtime(1, lock_memory=False)
        out["policy"] = os.sched_getscheduler(0)
        out["priority"] = os.sched_getparam(0).sched_priority

    b = threading.Thread(target=bystander)
    b.start()
    started.wait(5.0)
    t = threading.Thread(target=loop)
    t.start()
    t.join()
    finish.set()
    b.join()
    assert os.sched_getscheduler(0) == os.SCHED_OTHER
    assert other_policy == [os.SCHED_OTHER]
    if out["warnings"]:  # neither CAP_SYS_NICE nor RLIMIT_RTPRIO: a warning, the thread unchanged
        assert "SCHED_FIFO priority 1 not permitted" in str(out["warnings"])
        assert out["policy"] == os.SCHED_OTHER
        return
    assert out["policy"] == os.SCHED_FIFO and out["priority"] == 1
