"""The paper trajectory (typos fixed) and the scenario loader."""

from __future__ import annotations

from pathlib import Path

import pytest

from wamrt.config import ConfigError, Scenario, load_scenario, scenario_from_table
from wamrt.trajectory import PRINTED_PHASE1, PaperTrajectory
from wamrt.trajectory_settings import TrajectorySettings

PAPER_TOML = Path(__file__).parents[2] / "wamrt" / "scenarios" / "paper.toml"


def test_endpoints_match_the_paper():
    s = PaperTrajectory().sampler()
    r0 = s.sample(0.0)
    assert r0.x == pytest.approx((-0.4691, 0.1193), abs=1e-12)
    assert r0.xd == pytest.approx((0.0, 0.0), abs=1e-12)
    assert r0.xdd == pytest.approx((0.0, 0.0), abs=1e-12)
    r2 = s.sample(2.0)
    assert r2.x == pytest.approx((0.1, 0.6), abs=2e-4)
    assert s.sample(10.0).x[0] == pytest.approx(0.1)


def test_c1_continuous_at_the_switch():
    s = PaperTrajectory().sampler()
    eps = 1e-9
    a, b = s.sample(2.0 - eps), s.sample(2.0 + eps)
    for k in range(2):
        assert a.x[k] == pytest.approx(b.x[k], abs=1e-8)
        assert a.xd[k] == pytest.approx(b.xd[k], abs=1e-7)
        assert a.xdd[k] == pytest.approx(b.xdd[k], abs=1e-6)


def test_printed_coefficients_are_discontinuous_and_close_to_ours():
    printed = PaperTrajectory(TrajectorySettings(use_printed=True)).sampler()
    ours = PaperTrajectory().sampler()
    gap = printed.sample(2.0 - 1e-9).x[0] - printed.sample(2.0 + 1e-9).x[0]
    assert gap == pytest.approx(0.0005, abs=2e-4)
    for t in (0.5, 1.0, 1.5, 1.9):
        assert printed.sample(t).x == pytest.approx(ours.sample(t).x, abs=1e-3)
    assert PRINTED_PHASE1["x"][3] == pytest.approx(PaperTrajectory().coefficients()[0][3], rel=1e-3)


def test_velocity_is_the_derivative_of_position():
    s = PaperTrajectory().sampler()
    h = 1e-6
    for t in (0.3, 1.2, 1.99, 2.5, 7.0):
        p, m = s.sample(t + h), s.sample(t - h)
        r = s.sample(t)
        for k in range(2):
            assert (p.x[k] - m.x[k]) / (2 * h) == pytest.approx(r.xd[k], abs=1e-6)
            assert (p.xd[k] - m.xd[k]) / (2 * h) == pytest.approx(r.xdd[k], abs=1e-5)


def test_the_shipped_scenario_equals_the_defaults():
    sc = load_scenario(PAPER_TOML)
    assert sc == Scenario()


@pytest.mark.parametrize(
    ("table", "match"),
    [
        ({"emulator": {"stifness": 1.0}}, "emulator.stifness"),
        ({"trajectory": {"omega": "fast"}}, "trajectory.omega"),
        ({"impedance": {"M_d": [-1.0, 1.0]}}, "M_d"),
        ({"impedance": {"K_d": [1.0, 2.0, 3.0]}}, "K_d"),
        ({"bogus": {}}, "bogus"),
        ({"emulator": {"stiffness": float("inf")}}, "finite"),
        ({"emulator": {"surface": 1}}, "true or false"),
        ({"emulator": {"dof": 6}}, "emulator.dof: must be 4 or 7"),
        ({"emulator": {"joint_encoders": "yes"}}, "emulator.joint_encoders"),
    ],
)
def test_bad_scenarios_name_the_key(table, match):
    with pytest.raises(ConfigError, match=match):
        scenario_from_table(table)


def test_emulator_variants_from_a_scenario():
    sc = scenario_from_table({"emulator": {"dof": 7, "joint_encoders": True}})
    assert (sc.emulator.dof, sc.emulator.joint_encoders) == (7, True)
    assert sc.to_table()["emulator"]["dof"] == 7


def test_missing_and_invalid_files(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_scenario(tmp_path / "none.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[emulator\n")
    with pytest.raises(ConfigError, match="invalid TOML"):
        load_scenario(bad)
