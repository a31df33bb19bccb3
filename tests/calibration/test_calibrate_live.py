"""``wamrt calibrate`` on the live stack, end to end: the daemon and the emulator as processes (as ``make
run`` starts them) with a 1 kg tool the daemon's model does not know, the command over Zenoh (``rpc/move_to``,
the state telemetry, ``rpc/resume_task``), its calibration file against the same procedure lock-step."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from wamrt.config import ProcessConfig, Scenario
from wamrt.settings import replace

pytest.importorskip("pybullet")


@pytest.mark.process
@pytest.mark.slow
def test_the_live_calibration_finds_the_tool_the_lockstep_one_finds() -> None:
    from dashboard.demo import DemoStack, free_port
    from wamrt.calibration.lockstep import calibrate_lockstep
    from wamrt.calibration.procedure import ProcedureSettings
    from wamrt.experiment.fidelity import TIMING_FAULTS
    from wamrt.gravity.calfile import load_calibration
    from wamrt.rt.service import daemon_model, load_compensator

    base = ProcessConfig()
    cfg = replace(base, emulator=replace(base.emulator, payload_kg=1.0))
    with tempfile.TemporaryDirectory(prefix="wamrt-calibrate-live-") as tmp:
        work = Path(tmp)
        cfg = replace(cfg, auth=replace(cfg.auth, token_file=str(work / "token")))
        stack = DemoStack(
            cfg, bus="udp_multicast", port=free_port(), zenoh_port=free_port(), workdir=work, dashboard=False
        )
        stack.start()
        try:
            out = work / "gravity.json"
            argv = ["calibrate", "--config", str(work / "client.toml"), "--out", str(out)]
            # A stall of this 2-core machine can silence the loop long enough for the safety puck's
            # heartbeat or the daemon's reply check to fault the arm, as a real arm's would: the procedure
            # stops, says so, and is run again once. Any other failure fails at once.
            for attempt in range(2):
                assert stack.activate(90.0) == "active", stack.log_tail("daemon")
                try:
                    run = subprocess.run(
                        [sys.executable, "-m", "wamrt", *argv, "--hold", "2", "--settle", "0.5", "--json"],
                        capture_output=True,
                        text=True,
                        timeout=240,  # 65 s here
                    )
                except subprocess.TimeoutExpired as e:
                    said = e.stderr.decode(errors="replace") if isinstance(e.stderr, bytes) else str(e.stderr)
                    pytest.fail(
                        f"wamrt calibrate did not end in 240 s; it said:\n{said[-2000:]}\n"
                        f"daemon:\n{stack.log_tail('daemon')}\nemulator:\n{stack.log_tail('emulator')}"
                    )
                timing = any(k in run.stderr for k in TIMING_FAULTS)
                if run.returncode == 0 or attempt == 1 or not timing:
                    break
            assert run.returncode == 0, run.stderr[-2000:]
            report = json.loads(run.stdout)
            st = stack.status()
            # the arm is given back to its task, still active, no fault
            assert st.get("mode") == "active" and not st.get("fault"), st
        finally:
            stack.stop()
            stack.cleanup()
        live = load_calibration(out)
        assert report["calibration"]["moments"] == json.loads(out.read_text())["moments"]
    lock = calibrate_lockstep(
        Scenario(emulator=cfg.emulator),
        daemon_model(cfg),
        load_compensator(cfg.daemon.compensator),
        settings=ProcedureSettings(hold_s=2.0, settle_s=0.5),
    )
    # The forearm's first moment carries the tool (1 kg x 9.81 x its lever, several N m): live and lock-step
    # agree within 5 % of it, the upper arm's within 0.3 N m.
    w2_live, w2_lock = live.moments.w2, lock.moments.w2
    print(f"live w1 {live.moments.w1} w2 {w2_live}; lock-step w1 {lock.moments.w1} w2 {w2_lock}")
    scale = max(abs(w2_lock[0]), abs(w2_lock[1]))
    assert scale > 2.0
    for a, b in zip(w2_live, w2_lock, strict=True):
        assert abs(a - b) < 0.05 * scale, (w2_live, w2_lock)
    for a, b in zip(live.moments.w1, lock.moments.w1, strict=True):
        assert abs(a - b) < 0.3, (live.moments.w1, lock.moments.w1)
