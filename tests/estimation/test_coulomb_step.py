"""The HOSM observer's backward-Euler Coulomb step of both joints together (``coulomb_step``)."""

from __future__ import annotations

import itertools
import random

import pytest

from wamrt.estimation.hosm_observer import HosmObserver, coulomb_step
from wamrt.model import PlanarWamModel
from wamrt.model.dynamics import gravity_torque, mass_matrix
from wamrt.model.params import TRUE_PARAMS

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)
HOME = (-2.0, 3.13)
DT = 0.002


def _inverse(m: tuple[float, float, float, float]) -> tuple[float, float, float]:
    d = m[0] * m[3] - m[1] * m[2]
    return m[3] / d, -m[1] / d, m[0] / d


def _admissible(
    v: tuple[float, float], minv: tuple[float, float, float], fc: tuple[float, float], c: tuple[float, float]
) -> bool:
    """Backward Euler's friction law: v' = v - dt M^-1 c; |c_i| <= fc_i, and c_i = fc_i sign(v'_i) unless
    v'_i = 0."""
    m00, m01, m11 = minv
    vn = (v[0] - DT * (m00 * c[0] + m01 * c[1]), v[1] - DT * (m01 * c[0] + m11 * c[1]))
    for i in (0, 1):
        if abs(c[i]) > fc[i] + 1e-12:
            return False
        if abs(vn[i]) > 1e-9 and abs(c[i] - fc[i] * (1.0 if vn[i] > 0 else -1.0)) > 1e-9:
            return False
    return True


@pytest.mark.parametrize("q", [HOME, (-0.55, 2.0), (-1.5, 2.5), (-2.09, 2.30)])
def test_the_step_satisfies_the_friction_law_of_both_joints(q: tuple[float, float]) -> None:
    minv = _inverse(mass_matrix(MODEL, q))
    fc = (MODEL.params.fc1, MODEL.params.fc2)
    rng = random.Random(1)
    for _ in range(500):
        scale = rng.choice((1e-4, 1e-3, 1e-2, 0.1))
        v = (rng.uniform(-scale, scale), rng.uniform(-scale, scale))
        c = coulomb_step(v[0], v[1], *minv, fc[0], fc[1], DT, True)
        assert _admissible(v, minv, fc, c), (q, v, c)


def test_the_per_joint_solution_is_not_admissible_near_the_folded_arm() -> None:
    """What the step replaces: each joint solved on M^-1's diagonal. At the home pose, with both joints held
    (small predicted rates), that split leaves a held joint moving."""
    minv = _inverse(mass_matrix(MODEL, HOME))
    fc = (MODEL.params.fc1, MODEL.params.fc2)
    bad = 0
    for v in itertools.product((-2e-3, -5e-4, 5e-4, 2e-3), repeat=2):
        per_joint = tuple(
            max(-fc[i], min(fc[i], v[i] / (DT * (minv[0] if i == 0 else minv[2])))) for i in (0, 1)
        )
        bad += not _admissible(v, minv, fc, per_joint)  # type: ignore[arg-type]
        assert _admissible(v, minv, fc, coulomb_step(v[0], v[1], *minv, fc[0], fc[1], DT, True))
    assert bad > 0


def test_an_arm_held_still_at_home_shows_no_external_force() -> None:
    """The observer on an arm that does not move (the friction holds it) while the commanded torque differs
    from gravity by less than F_c on each joint: the force estimate stays near zero (it was 5-20 N with the
    per-joint step, the phantom the dashboard showed at activation)."""
    obs = HosmObserver(MODEL)
    obs.reset(HOME)
    g = gravity_torque(MODEL, HOME)
    tau = (g[0] + 0.5 * MODEL.params.fc1, g[1] - 0.5 * MODEL.params.fc2)
    worst = 0.0
    for _ in range(500):
        out = obs.update(HOME, tau, DT)
        worst = max(worst, abs(out.f_ext_hat[0]), abs(out.f_ext_hat[1]))
    assert worst < 0.5, worst
