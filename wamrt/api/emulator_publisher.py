"""The emulator's publisher process (started by ``EmulatorApi``): ``sim/truth`` and ``sim/cycles`` from the
emulator's shared-memory truth ring (:mod:`wamrt.api.truth_ring`), so that no Zenoh call runs in the process
that answers the bus.

``python -m wamrt.api.emulator_publisher RING_NAME`` with ``{"zenoh": {...ZenohSettings...},
"rate_hz": R, "cycles_every_s": S}`` on stdin: opens a Zenoh session as the emulator's own (its settings,
its role), publishes the newest record as ``sim/truth`` at ``R`` Hz and the GET P records as a
``sim/cycles`` batch every ``S`` s. Ends when the emulator sets the ring's stop flag, when the emulator ends
(PR_SET_PDEATHSIG, parent check) or on SIGTERM. Prints ``ready`` on stdout once its publishers are
declared.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import sys
import time
from types import SimpleNamespace
from typing import Any

import numpy as np

from wamrt.api import payloads
from wamrt.api.truth_ring import COLUMNS, CYCLE, TruthRing
from wamrt.settings import load

_C = {name: i for i, name in enumerate(COLUMNS)}


def row_truth(row: np.ndarray) -> Any:
    """An emulator ``Truth``'s fields (attribute access) from a ring row."""
    r = [float(v) for v in row]

    def pair(name: str) -> tuple[float, float]:
        return (r[_C[name + "_1"]], r[_C[name + "_2"]])

    return SimpleNamespace(
        t=r[_C["t"]],
        q=pair("q"),
        qd=pair("qd"),
        x=pair("x"),
        xd=pair("xd"),
        f_contact=pair("f"),
        tau_applied=pair("tau"),
        penetration=r[_C["penetration"]],
    )


def main(argv: list[str] | None = None) -> int:
    import zenoh

    from wamrt.api.session import arm_keys, open_session
    from wamrt.config import ProcessConfig, ZenohSettings

    args = sys.argv[1:] if argv is None else argv
    parent = os.getppid()
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM, 0, 0, 0)  # PR_SET_PDEATHSIG
    stop = {"now": False}
    signal.signal(signal.SIGTERM, lambda *_: stop.__setitem__("now", True))
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C goes to the emulator, which stops us
    opts: dict[str, Any] = json.loads(sys.stdin.readline())
    # The emulator's own Zenoh settings and role: this process reaches the network as the emulator does.
    cfg = ProcessConfig(zenoh=load(opts["zenoh"], ZenohSettings, "zenoh"))
    period = 1.0 / float(opts.get("rate_hz", 100.0))
    cycles_every = float(opts.get("cycles_every_s", 0.05))
    ring = TruthRing(name=args[0])
    keys = arm_keys(cfg)
    session = open_session(cfg, "emulator")
    truth_pub = session.declare_publisher(
        keys.sim_truth,
        encoding=zenoh.Encoding.APPLICATION_JSON,
        congestion_control=zenoh.CongestionControl.DROP,
    )
    cycles_pub = session.declare_publisher(
        keys.sim_cycles,
        encoding=zenoh.Encoding.APPLICATION_OCTET_STREAM,
        congestion_control=zenoh.CongestionControl.BLOCK,
    )
    print("ready", flush=True)
    batch: list[tuple[float, Any]] = []
    next_t = time.monotonic()
    next_cycles = next_t + cycles_every
    checks = 0
    try:
        while not stop["now"] and not ring.stopped:
            next_t += period
            delay = next_t - time.monotonic()
            if delay < -period:  # fell behind (stall): skip the missed samples
                next_t = time.monotonic()
            elif delay > 0:
                time.sleep(delay)
            rows, _lost = ring.read_new()
            if rows.shape[0]:
                truth_pub.put(payloads.dumps(payloads.truth_message(row_truth(rows[-1]))))
                batch.extend((float(r[_C["t_mono"]]), row_truth(r)) for r in rows if r[_C["kind"]] == CYCLE)
            if time.monotonic() >= next_cycles:
                next_cycles += cycles_every
                if batch:
                    cycles_pub.put(payloads.cycles_payload(batch))
                    batch = []
            checks += 1
            if checks % 100 == 0 and os.getppid() != parent:
                break
    finally:
        with contextlib.suppress(Exception):
            truth_pub.undeclare()
            cycles_pub.undeclare()
        with contextlib.suppress(Exception):
            session.close()
        ring.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
