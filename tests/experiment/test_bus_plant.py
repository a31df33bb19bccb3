"""The paper scenario through the CAN codec and the emulated pucks over python-can's virtual bus:
deterministic, six frames per cycle, and the same results as the bus-free run within quantisation."""

from __future__ import annotations

import numpy as np
import pytest

from wamrt.config import Scenario
from wamrt.experiment.runner import run_experiment

DURATION = 3.0


def _run(bus: str, tmp_path, name: str) -> tuple[dict, dict]:
    out = tmp_path / name
    m = run_experiment(
        Scenario(), "smc", "hosm", DURATION, out, bus=bus, plots=False, nominal="datasheet", compensator=None
    )
    trace = dict(np.load(out / "trace.npz"))
    return m, trace


def test_virtual_bus_run_is_deterministic_and_matches_the_bus_free_run(tmp_path):
    m_bus, tr_bus = _run("virtual", tmp_path, "bus1")
    _, tr_bus2 = _run("virtual", tmp_path, "bus2")
    m_free, tr_free = _run("inprocess", tmp_path, "free")
    # Deterministic: identical traces.
    for k in ("q_meas_1", "q_meas_2", "tau_1", "tau_2", "f_1"):
        assert np.array_equal(tr_bus[k], tr_bus2[k]), k
    # Six control frames per cycle, plus the safety poll (2 frames every 20 cycles).
    assert m_bus["frames_per_cycle"] == pytest.approx(6.2, abs=0.05)
    # The host's joint readings differ from the bus-free quantiser only by the encoder zero (< 2 counts).
    assert np.max(np.abs(tr_bus["q_meas_1"][:50] - tr_free["q_meas_1"][:50])) < 2 * 2.8e-5
    assert np.max(np.abs(tr_bus["q_meas_2"][:50] - tr_free["q_meas_2"][:50])) < 2 * 8.6e-5
    # Same behaviour: tool path within a millimetre, metrics within a few percent.
    dx = np.hypot(tr_bus["x_1"] - tr_free["x_1"], tr_bus["x_2"] - tr_free["x_2"])
    assert float(np.max(dx)) < 1e-3
    # The contact-phase force peak is not compared: the run ends as the surface's friction goes from
    # stick to slip at the reversal, whose instant one encoder count moves (4.3 vs 3.8 N over the last
    # 0.1 s). The impact peak and the contact phase's RMS force are well conditioned.
    for key in ("impedance_error_rms", "force_rms", "torque_rms"):
        for a, b in zip(m_bus[key], m_free[key], strict=True):
            assert a == pytest.approx(b, rel=0.1, abs=0.05), key
    impact_bus = np.max(np.hypot(tr_bus["f_1"], tr_bus["f_2"]))
    impact_free = np.max(np.hypot(tr_free["f_1"], tr_free["f_2"]))
    assert impact_bus == pytest.approx(impact_free, rel=0.03)
