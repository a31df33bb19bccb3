"""``wamrt emulator``'s arm is built from the configuration's ``[emulator]`` variant keys and traces its
frames with ``--bus-log``."""

from __future__ import annotations

from pathlib import Path

import pytest

from wamrt.config import Scenario, config_from_table
from wamrt.protocol import codec
from wamrt.protocol.bus import FramePort, open_bus
from wamrt.protocol.bus_log import read_frames
from wamrt.settings import replace

pytest.importorskip("pybullet")


def test_the_emulator_node_builds_the_configured_variant_and_traces_its_frames(tmp_path: Path) -> None:
    from sim_backend.node import EmulatorNode, EmulatorOptions

    cfg = config_from_table({"emulator": {"dof": 7, "joint_encoders": True}})
    scenario = replace(Scenario(), emulator=cfg.emulator)  # as `wamrt emulator` does without --scenario
    log_path = tmp_path / "emu.log"
    opts = EmulatorOptions("virtual", "wamrt-emu-options", bus_log=str(log_path))
    node = EmulatorNode(scenario, opts)
    host = FramePort(open_bus("virtual", "wamrt-emu-options"))
    try:
        assert node.arm.variant.dof == 7 and [p.node for p in node.arm.wrist] == [5, 6, 7]
        assert all(m.joint_counts is not None for m in node.arm.motors)
        host.send(7, codec.encode_get(5))
        node.arm.process_pending()
        assert host.recv(1.0) is not None  # puck 7 answers
    finally:
        host.close()
        node.stop()
    frames = [(m.arbitration_id, bytes(m.data), m.is_rx, m.channel) for m in read_frames(log_path)]
    assert frames == [(0x007, b"\x05", True, "virtual"), (0x4E6, bytes.fromhex("85000000"), False, "virtual")]


def test_serving_puts_the_emulator_out_of_the_collectors_reach_whichever_entry_point() -> None:
    """``run()`` (the stdin-driven emulator of the benches) freezes the heap as ``start()`` does: a full
    collection of PyBullet's and the model's objects stalled the emulator 30 ms (a host fault at 1 kHz)."""
    import gc
    import threading

    from sim_backend.node import EmulatorNode, EmulatorOptions

    gc.unfreeze()
    node = EmulatorNode(Scenario(), EmulatorOptions("virtual", "wamrt-emu-freeze"))
    t = threading.Thread(target=node.run, daemon=True)
    try:
        t.start()
        for _ in range(200):
            if gc.get_freeze_count() > 0:
                break
            threading.Event().wait(0.01)
        assert gc.get_freeze_count() > 0
    finally:
        node.stopping.set()
        t.join(2.0)
        node.stop()
        gc.unfreeze()
    assert not t.is_alive()


def test_after_a_stall_the_world_catches_up_a_few_steps_a_tick() -> None:
    """A 10 ms stall of the emulator becomes several short ticks (each out of the next request's way), not
    one long one; a stall past ``MAX_DEBT_S`` is not caught up at all."""
    from sim_backend.node import CATCH_UP_STEPS, MAX_DEBT_S, EmulatorNode, EmulatorOptions

    node = EmulatorNode(Scenario(), EmulatorOptions("virtual", "wamrt-emu-catch-up"))
    try:
        h = node.world.dt
        steps: list[int] = []
        real_advance = node.world.advance

        def counting(n: int, braked: bool) -> None:
            steps.append(n)
            real_advance(n, braked)

        node.world.advance = counting  # type: ignore[method-assign]
        node._advance(10e-3 + 0.1 * h)
        assert steps == [CATCH_UP_STEPS] and node.world.lead == pytest.approx(10e-3 + 0.1 * h - 3 * h)
        while node._debt >= h:
            node._advance(h)
        # every step of the stall's time taken, CATCH_UP_STEPS at a time, none lost
        assert max(steps) == CATCH_UP_STEPS and sum(steps) == round(10e-3 / h) + len(steps) - 1
        steps.clear()
        node._advance(MAX_DEBT_S * 2)
        assert steps == [CATCH_UP_STEPS] and node._debt < h
    finally:
        node.stop()
