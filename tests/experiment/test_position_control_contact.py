"""The paper's Fig. 14 on this plant: position control pressing toward a reference inside the surface. The
force grows to the surface stiffness times the depth on the paper's surface and, on a near-rigid one, until
the joint torque limit holds it; it does not grow without bound (``wamrt/scenarios/rigid_surface.toml``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import wamrt
from wamrt.experiment.runner import load_trace, run_experiment
from wamrt.validate import load_scenario

pytest.importorskip("pybullet")

SCENARIOS = Path(wamrt.__file__).parent / "scenarios"


def _run(tmp_path: Path, name: str) -> tuple[dict, np.ndarray, np.ndarray]:
    m = run_experiment(
        load_scenario(SCENARIOS / name), "position", duration=10.0, out_dir=tmp_path, plots=False
    )
    cols, _ = load_trace(tmp_path / "trace.npz")
    t = np.asarray(cols["t"])
    return m, t, np.hypot(np.asarray(cols["f_1"]), np.asarray(cols["f_2"]))


def test_on_the_papers_surface_the_force_is_its_stiffness_times_the_depth(tmp_path: Path) -> None:
    sc = load_scenario(SCENARIOS / "paper.toml")
    m, _t, _f = _run(tmp_path, "paper.toml")
    assert m["fault"] == ""
    # the reference is 2 cm inside; the arm gets most of the way there: k x penetration, 30-45 N
    assert 0.015 < m["penetration_max_m"] < 0.021
    assert m["force_peak_norm"] == pytest.approx(sc.emulator.stiffness * m["penetration_max_m"], rel=0.15)


def test_on_a_rigid_surface_the_torque_limit_holds_the_force(tmp_path: Path) -> None:
    m, t, f = _run(tmp_path, "rigid_surface.toml")
    assert m["fault"] == ""
    assert m["torque_peak"][0] == pytest.approx(25.0)  # J2 at [safety] torque_limit
    assert m["clamped_cycles"] > 0.5 * m["cycles"]
    assert m["penetration_max_m"] < 0.002  # 50 kN/m: 1 mm, not the reference's 2 cm
    # bounded: 40-70 N at its peak, and the last 2 s (the reference still sliding along the surface, the
    # force following the pose's leverage) no higher than the seconds of contact before them
    assert 40.0 < m["force_peak_norm"] < 70.0
    early, late = f[(t >= 2.0) & (t < 8.0)], f[t >= 8.0]
    assert late.max() <= early.max()
