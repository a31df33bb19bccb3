"""The state publisher process (``[telemetry] publisher = "process"``, started by ``DaemonApi``).

``python -m wamrt.api.publisher_proc RING_NAME`` with ``{"zenoh": {...ZenohSettings...}, "rate_hz": R,
"avoid_cpu": C}`` on stdin: attaches to the daemon's shared-memory telemetry ring (``wamrt.api.shm_ring``),
opens a Zenoh *client* session to the daemon's ``listen`` endpoints (the daemon routes it like any other
client: every subscriber of the daemon sees ``wam/<arm>/state`` as before), and publishes one JSON state
per record (``payloads.state_bytes``: the same bytes as the in-process publisher). Ends when the
daemon sets the ring's stop flag, when the daemon process ends (PR_SET_PDEATHSIG, parent check) or on
SIGTERM. Prints ``ready`` on stdout once the publisher is declared.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import time
from typing import Any

from wamrt.api import payloads
from wamrt.api.shm_ring import RingReader
from wamrt.settings import load, replace


def _die_with_parent() -> None:
    with contextlib.suppress(Exception):
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG


def _avoid_cpu(cpu: int) -> None:
    with contextlib.suppress(Exception):
        cpus = os.sched_getaffinity(0)
        if cpu in cpus and len(cpus) > 1:
            os.sched_setaffinity(0, cpus - {cpu})


def main(argv: list[str] | None = None) -> int:
    import zenoh

    from wamrt.api.session import arm_keys, open_session
    from wamrt.config import ProcessConfig, ZenohSettings

    args = sys.argv[1:] if argv is None else argv
    parent = os.getppid()
    _die_with_parent()
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the daemon, which stops us
    opts: dict[str, Any] = json.loads(sys.stdin.readline())
    zs = load(opts["zenoh"], ZenohSettings, "zenoh")
    cfg = ProcessConfig(zenoh=replace(zs, mode="client"))
    if opts.get("avoid_cpu") is not None:
        _avoid_cpu(int(opts["avoid_cpu"]))
    # Telemetry is best effort: under CPU contention this process yields to the loop's peers (the
    # emulator or the bus, whose late replies hold the loop's cycles); the ring absorbs seconds of backlog.
    # An absolute value: the daemon's helper threads (this process's parent) may run at a raised priority.
    with contextlib.suppress(OSError):
        os.setpriority(os.PRIO_PROCESS, 0, int(opts.get("nice", 10)))
    ring = RingReader(args[0])
    keys = arm_keys(cfg)
    # batch a few records per wake-up (1 kHz: 2 ms, 100 Hz and below: 5 ms; the latency this adds)
    poll_s = min(0.005, max(0.001, 2.0 / float(opts.get("rate_hz", 100.0))))
    session = open_session(cfg, "client")
    pub = session.declare_publisher(
        keys.state,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.DROP,
    )
    print("ready", flush=True)
    published = 0
    observer_of: dict[tuple[Any, ...], str] = {}
    fmt = payloads.state_bytes
    put = pub.put
    n_checks = 0
    try:
        while not stop["now"] and not ring.stopped:
            recs = ring.read_new()
            if not recs:
                time.sleep(poll_s)
                n_checks += 1
                if n_checks % 200 == 0 and os.getppid() != parent:
                    break
                continue
            p99 = ring.p99
            dropped = ring.dropped
            for r in recs:
                gk = tuple((k, *v) for k, v in r.gains.items())
                obs = observer_of.get(gk)
                if obs is None:
                    if len(observer_of) > 256:
                        observer_of.clear()
                    obs = observer_of[gk] = payloads.observer_json(r.gains)
                put(fmt(r, obs, p99, dropped))
                published += 1
            ring.report(published)
    finally:
        ring.report(published)
        with contextlib.suppress(Exception):
            pub.undeclare()
        with contextlib.suppress(Exception):
            session.close()
        ring.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
