"""The gravity fit on synthetic holding torques, the calibration file's checks and the calibrated model."""

from __future__ import annotations

import json
import math
import random
from pathlib import Path

import pytest

from sim_backend.plant_errors import with_payload
from wamrt.calibration.procedure import POSES
from wamrt.config import ConfigError
from wamrt.gravity.calfile import calibrated_model, load_calibration
from wamrt.gravity.fit import (
    CalibrationError,
    FirstMoments,
    fit_first_moments,
    gravity_from_moments,
    moments_of_model,
)
from wamrt.model.dynamics import compute_all_terms, gravity_torque
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import DATASHEET_PARAMS, TRUE_PARAMS

LOADED = PlanarWamModel.from_params(with_payload(TRUE_PARAMS, 1.5))


def _moments(m: PlanarWamModel) -> FirstMoments:
    return moments_of_model(m.g1a, m.beta1, m.g1b, m.alpha1, m.g2, m.beta2)


def test_moments_of_a_model_give_its_gravity() -> None:
    m = _moments(LOADED)
    for q in [(-0.3, 0.7), (1.0, -0.5), (-2.0, 3.1)]:
        assert gravity_from_moments(m, q) == pytest.approx(gravity_torque(LOADED, q), abs=1e-12)


def test_fit_recovers_known_vectors_from_noisy_torques() -> None:
    rng = random.Random(1)
    true = _moments(LOADED)
    poses = list(POSES)
    torques = []
    for q in poses:
        g = gravity_torque(LOADED, q)
        torques.append((g[0] + rng.gauss(0.0, 0.01), g[1] + rng.gauss(0.0, 0.01)))
    fitted, residuals = fit_first_moments(poses, torques)
    for a, b in ((fitted.w1, true.w1), (fitted.w2, true.w2)):
        assert a == pytest.approx(b, abs=0.05)
    assert max(abs(r) for res in residuals for r in res) < 0.04
    # Torques, not vectors: over the whole joint range the fitted gravity is within a few hundredths.
    worst = max(
        abs(gravity_from_moments(fitted, (q1, q2))[j] - gravity_torque(LOADED, (q1, q2))[j])
        for q1 in (-2.0, -1.0, 0.0, 1.0)
        for q2 in (-0.9, 0.5, 2.0, 3.1)
        for j in (0, 1)
    )
    assert worst < 0.12, worst


def test_fit_without_noise_is_exact() -> None:
    torques = [gravity_torque(LOADED, q) for q in POSES]
    fitted, _ = fit_first_moments(POSES, torques)
    assert fitted.w1 == pytest.approx(_moments(LOADED).w1, abs=1e-3)
    assert fitted.w2 == pytest.approx(_moments(LOADED).w2, abs=1e-3)


def test_fit_refuses_poses_that_leave_a_vector_unobservable() -> None:
    poses = [(-0.5, 0.2), (-0.5, 0.2001), (-0.5001, 0.2)]
    with pytest.raises(CalibrationError, match="observable"):
        fit_first_moments(poses, [gravity_torque(LOADED, q) for q in poses])
    with pytest.raises(CalibrationError, match="at least 3"):
        fit_first_moments(POSES[:2], [(0.0, 0.0)] * 2)


def test_calibrated_model_has_the_fitted_gravity_and_keeps_the_rest() -> None:
    nominal = PlanarWamModel.from_params(DATASHEET_PARAMS)
    cal = calibrated_model(nominal, _moments(LOADED))
    q, qd = (-0.7, 1.6), (0.3, -0.2)
    assert gravity_torque(cal, q) == pytest.approx(gravity_torque(LOADED, q), abs=1e-12)
    a, b = compute_all_terms(cal, q, qd), compute_all_terms(nominal, q, qd)
    assert a.G == pytest.approx(gravity_torque(LOADED, q), abs=1e-12)
    assert (a.x, a.J, a.M, a.Cqd, a.F) == (b.x, b.J, b.M, b.Cqd, b.F)
    assert cal.params.name == "datasheet+gravcal"


def _write(tmp_path: Path, data: object) -> Path:
    p = tmp_path / "cal.json"
    p.write_text(json.dumps(data))
    return p


GOOD = {"format": "wamrt-gravity-calibration", "version": 1, "moments": {"w1": [0.1, 9.0], "w2": [-0.4, 2.1]}}


def test_a_minimal_file_loads(tmp_path: Path) -> None:
    cal = load_calibration(_write(tmp_path, GOOD))
    assert cal.moments == FirstMoments((0.1, 9.0), (-0.4, 2.1))


@pytest.mark.parametrize(
    ("data", "names"),
    [
        ({**GOOD, "moment": 1}, "unknown key 'moment'"),
        ({**GOOD, "format": "x"}, "format"),
        ({**GOOD, "version": 2}, "version"),
        ({**GOOD, "moments": {"w1": [0.1, 9.0]}}, "moments"),
        ({**GOOD, "moments": {"w1": [0.1, "9"], "w2": [0.0, 1.0]}}, "moments.w1"),
        ({**GOOD, "moments": {"w1": [0.1, 9.0], "w2": [0.0, math.nan]}}, "moments.w2"),
        ({**GOOD, "poses": [{"target": [0, 0]}]}, r"poses\[0\]"),
        ([1, 2], "JSON object"),
    ],
)
def test_a_malformed_file_is_refused_naming_the_key(tmp_path: Path, data: object, names: str) -> None:
    with pytest.raises(ConfigError, match=names) as e:
        load_calibration(_write(tmp_path, data))
    assert "daemon.gravity_calibration" in str(e.value) and "cal.json" in str(e.value)


def test_a_missing_or_non_json_file_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_calibration(tmp_path / "none.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ConfigError, match="not JSON"):
        load_calibration(p)
