"""The operator's E-stop through the daemon's RPC (what the dashboard's button sends), against the emulator
process: zero torque on the bus once the request is applied, latched until the pendant releases it and the
fault is reset (``wamrt bench --target estop`` prints the cycles it takes; here only what must always
hold is asserted, with a margin a loaded machine keeps)."""

from __future__ import annotations

import pytest

from wamrt.bench.estop import nonzero_torques_between, run_estop_bench, zero_torque_cycles
from wamrt.protocol import codec, ids

pytestmark = pytest.mark.process

GET_P = (ids.ID_GET_P_GROUP4, b"\x30")


def test_the_cycles_to_zero_torque_are_counted_from_the_bus() -> None:
    nonzero = codec.encode_torques(10, -10, 5, 3)
    zero = codec.encode_torques(0, 0, 0, 0)
    frames = [
        (0.000, *GET_P),
        (0.001, ids.ID_TORQUES, nonzero),
        (0.002, *GET_P),  # the request leaves at 0.0015: this cycle's torque is still the law's
        (0.003, ids.ID_TORQUES, nonzero),
        (0.004, *GET_P),
        (0.005, ids.ID_TORQUES, zero),
    ]
    assert zero_torque_cycles(frames, 0.0015) == (2, pytest.approx(0.0035))
    assert zero_torque_cycles(frames, 0.0035) == (1, pytest.approx(0.0015))
    assert zero_torque_cycles(frames, 0.0055) is None
    assert nonzero_torques_between(frames, 0.0, 0.0045) == 2
    assert nonzero_torques_between(frames, 0.004, 0.01) == 0


def test_estop_rpc_zeroes_the_torque_and_nothing_nonzero_follows_the_reply() -> None:
    r = run_estop_bench(rate_hz=500.0, repeats=2)
    assert r["tries"] == 2 and r["missed"] == 0, r
    assert r["nonzero_after_reply"] == 0, r
    assert r["cycles_max"] <= 25, r  # 50 ms at 500 Hz: the bench prints the figure (at most 2 here)
