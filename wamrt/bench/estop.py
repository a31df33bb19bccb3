"""``wamrt bench --target estop``: from the operator's E-stop request to zero torque on the bus, in cycles.

The daemon runs as ``wamrt daemon`` runs it (its loop, its Zenoh API) against the emulator process on
udp_multicast, its every frame logged with CLOCK_MONOTONIC stamps (``wamrt.protocol.bus_log``). Each try: the
arm active, a Zenoh client of the daemon sends ``rpc/estop`` (the dashboard's button sends the same query);
then the emulated pendant releases the E-stop, the fault is reset and the arm activated again. Afterwards the
log tells, per try, how many cycles (GET P frames to the arm) the bus saw from the moment the request left
the client to the first packed-torque frame of all zeros (``cycles``: 1 means the next cycle's torque was
zero), and how long that took (``ms``); and the non-zero torque frames sent after the RPC's reply left
(``nonzero_after_reply``: the reply leaves only once the loop applied the E-stop, so this is always 0).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from wamrt.config import ProcessConfig
from wamrt.protocol import codec, ids
from wamrt.protocol.properties import MotorProp
from wamrt.settings import replace

GET_P = (ids.ID_GET_P_GROUP4, bytes((int(MotorProp.P),)))
"""The per-cycle position request as it appears on the bus (id, data)."""


def zero_torque_cycles(frames: list[tuple[float, int, bytes]], t_request: float) -> tuple[int, float] | None:
    """(cycles, s) from ``t_request`` to the first all-zero packed-torque frame after it: the GET P frames
    sent in between, that frame's own cycle included; None if no such frame follows."""
    cycles = 0
    for t, arb, data in frames:
        if t < t_request:
            continue
        if (arb, data) == GET_P:
            cycles += 1
        elif (
            arb == ids.ID_TORQUES
            and len(data) == codec.TORQUE_DLC
            and codec.decode_torques(data) == (0, 0, 0, 0)
        ):
            return cycles, t - t_request
    return None


def nonzero_torques_between(frames: list[tuple[float, int, bytes]], t0: float, t1: float) -> int:
    """Packed-torque frames with a non-zero slot stamped within [t0, t1] (s)."""
    return sum(
        1
        for t, arb, data in frames
        if t0 <= t <= t1 and arb == ids.ID_TORQUES and len(data) == codec.TORQUE_DLC
        if codec.decode_torques(data) != (0, 0, 0, 0)
    )


def run_estop_bench(
    rate_hz: float = 500.0, repeats: int = 20, config: ProcessConfig | None = None
) -> dict[str, Any]:
    """``repeats`` E-stops of the active arm; per try the cycles and milliseconds to zero torque."""
    from dashboard.demo import free_port
    from wamrt.api.client import Client
    from wamrt.api.daemon_api import serve
    from wamrt.bench.loop import activate_arm, bench_emulator, placement, wait_until
    from wamrt.protocol.bus_log import BusLog, read_frames
    from wamrt.rt.service import make_daemon

    base = config or ProcessConfig()
    loop_cpu, other_cpu = placement()
    out: dict[str, Any] = {"rate_hz": rate_hz, "tries": 0, "cycles": [], "ms": [], "missed": 0}
    out["nonzero_after_reply"] = 0
    with tempfile.TemporaryDirectory(prefix="wamrt-estop-") as tmp:
        port = free_port()
        cfg = replace(
            base,
            loop=replace(base.loop, rate_hz=rate_hz, cpu=loop_cpu),
            bus=replace(base.bus, interface="udp_multicast"),
            zenoh=replace(base.zenoh, listen=(f"tcp/127.0.0.1:{port}",)),
            auth=replace(base.auth, token_file=str(Path(tmp) / "token")),
        )
        log_path = Path(tmp) / "bus.log"
        log = BusLog(str(log_path), "udp_multicast", clock=time.monotonic)
        emu = bench_emulator(other_cpu)
        daemon = make_daemon(cfg, bus_port=emu.port, bus_log=log)
        api = serve(daemon, cfg)
        client_cfg = replace(
            cfg, zenoh=replace(cfg.zenoh, mode="client", listen=(), connect=cfg.zenoh.listen)
        )
        sent: list[tuple[float, float]] = []
        try:
            daemon.start()
            if not wait_until(lambda: daemon.mode == "idle", 20.0):
                raise RuntimeError(f"the daemon did not come up: {daemon.mode} {daemon.fault}")
            with Client(client_cfg) as client:
                for _ in range(repeats):
                    if not activate_arm(daemon, emu):
                        raise RuntimeError(f"the arm did not become active: {daemon.mode} {daemon.fault}")
                    time.sleep(0.5)
                    t_send = time.monotonic()
                    ok, reply = client.call("estop")
                    sent.append((t_send, time.monotonic()))
                    if not ok:
                        raise RuntimeError(f"rpc/estop refused: {reply}")
                    wait_until(lambda: daemon.mode == "fault", 2.0)
                    time.sleep(0.2)
                    emu.press("release")
                    wait_until(
                        lambda: daemon.driver is not None and daemon.driver.safety_mode is not None, 1.0
                    )
                    time.sleep(0.2)
                    daemon.reset_fault()
                    wait_until(lambda: daemon.mode == "idle", 20.0)
        finally:
            daemon.stop()
            api.close()
            emu.close()
            log.close()
        frames = [(float(m.timestamp), m.arbitration_id, bytes(m.data)) for m in read_frames(log_path)]
    for t, t_reply in sent:
        got = zero_torque_cycles(frames, t)
        out["tries"] += 1
        out["nonzero_after_reply"] += nonzero_torques_between(frames, t_reply, t_reply + 0.15)
        if got is None:
            out["missed"] += 1
            continue
        out["cycles"].append(got[0])
        out["ms"].append(round(got[1] * 1e3, 2))
    out["cycles_max"] = max(out["cycles"], default=None)
    out["ms_max"] = max(out["ms"], default=None)
    out["pass"] = (
        out["missed"] == 0
        and out["tries"] == repeats
        and out["nonzero_after_reply"] == 0
        and (out["cycles_max"] or 99) <= 2
    )
    return out
