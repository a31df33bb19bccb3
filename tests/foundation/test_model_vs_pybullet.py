"""The closed-form model agrees with PyBullet on the same URDF, and its structural properties hold."""

from __future__ import annotations

import math
import random

import pybullet as pb
import pytest
from pybullet_utils.bullet_client import BulletClient

from sim_backend.urdf import URDF_PATH, render_urdf
from wamrt.model import (
    DATASHEET_PARAMS,
    TRUE_PARAMS,
    PlanarWamModel,
    cartesian_terms,
    compute_all_terms,
    coriolis_matrix,
    forward_dynamics,
    forward_kinematics,
    inverse_dynamics,
    inverse_kinematics,
    jacobian,
    jacobian_dot,
    mass_matrix,
    mass_matrix_dot,
)
from wamrt.model import linalg2 as la

N_STATES = 1000


@pytest.fixture(scope="module")
def bullet():
    c = BulletClient(connection_mode=pb.DIRECT)
    c.setGravity(0, 0, -TRUE_PARAMS.gravity)
    body = c.loadURDF(str(URDF_PATH), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE)
    yield c, body
    c.disconnect()


def _states(seed: int, n: int = N_STATES):
    rng = random.Random(seed)
    for _ in range(n):
        q = (rng.uniform(-2.2, 2.0), rng.uniform(-0.9, 3.1))
        qd = (rng.uniform(-4, 4), rng.uniform(-4, 4))
        qdd = (rng.uniform(-20, 20), rng.uniform(-20, 20))
        yield q, qd, qdd


def test_checked_in_urdf_is_the_true_parameter_set():
    assert URDF_PATH.read_text() == render_urdf(TRUE_PARAMS)


def test_mass_matrix_and_inverse_dynamics_match_pybullet(bullet):
    c, body = bullet
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    err_m = err_tau = 0.0
    for q, qd, qdd in _states(1):
        mb = c.calculateMassMatrix(body, list(q))
        mm = mass_matrix(model, q)
        err_m = max(err_m, *(abs(mb[i][j] - mm[2 * i + j]) for i in range(2) for j in range(2)))
        tb = c.calculateInverseDynamics(body, list(q), list(qd), list(qdd))
        tm = inverse_dynamics(model, q, qd, qdd, friction=False)
        err_tau = max(err_tau, abs(tb[0] - tm[0]), abs(tb[1] - tm[1]))
    assert err_m < 1e-9
    assert err_tau < 1e-9


def test_a_wrong_parameter_set_does_not_match_pybullet(bullet):
    """The comparison has teeth: the datasheet set disagrees with the true URDF."""
    c, body = bullet
    model = PlanarWamModel.from_params(DATASHEET_PARAMS)
    q, qd, qdd = next(_states(2, 1))
    tb = c.calculateInverseDynamics(body, list(q), list(qd), list(qdd))
    tm = inverse_dynamics(model, q, qd, qdd, friction=False)
    assert max(abs(tb[0] - tm[0]), abs(tb[1] - tm[1])) > 1e-2


def test_forward_kinematics_matches_pybullet_tool_point(bullet):
    c, body = bullet
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    p = TRUE_PARAMS
    for q, _, _ in _states(3, 200):
        for j in (0, 1):
            c.resetJointState(body, j, q[j])
        ls = c.getLinkState(body, 1, computeForwardKinematics=True)
        pos, orn = ls[4], ls[5]
        tool, _ = c.multiplyTransforms(pos, orn, (p.a2u, 0.0, p.a2v), (0, 0, 0, 1))
        x = forward_kinematics(model, q)
        # getLinkState reports link frames in single precision (about 6e-8 m at this reach).
        assert abs(tool[0] - x[0]) < 5e-7
        assert abs(tool[2] - x[1]) < 5e-7
        assert abs(tool[1]) < 5e-7


def test_mdot_minus_2c_is_skew_symmetric_and_mdot_is_the_derivative():
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    h = 1e-6
    for q, qd, _ in _states(4):
        md = mass_matrix_dot(model, q, qd)
        cm = coriolis_matrix(model, q, qd)
        n = la.madd(md, la.mscale(-2.0, cm))
        assert abs(n[0]) < 1e-8 and abs(n[3]) < 1e-8
        assert abs(n[1] + n[2]) < 1e-8
        m1 = mass_matrix(model, (q[0] + h * qd[0], q[1] + h * qd[1]))
        m0 = mass_matrix(model, (q[0] - h * qd[0], q[1] - h * qd[1]))
        for i in range(4):
            assert abs((m1[i] - m0[i]) / (2 * h) - md[i]) < 1e-6


def test_jacobian_and_its_derivative_match_finite_differences():
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    h = 1e-6
    for q, qd, _ in _states(5, 300):
        j = jacobian(model, q)
        for k in range(2):
            dq = [0.0, 0.0]
            dq[k] = h
            xp = forward_kinematics(model, (q[0] + dq[0], q[1] + dq[1]))
            xm = forward_kinematics(model, (q[0] - dq[0], q[1] - dq[1]))
            assert abs((xp[0] - xm[0]) / (2 * h) - j[k]) < 1e-7
            assert abs((xp[1] - xm[1]) / (2 * h) - j[2 + k]) < 1e-7
        jd = jacobian_dot(model, q, qd)
        jp = jacobian(model, (q[0] + h * qd[0], q[1] + h * qd[1]))
        jm = jacobian(model, (q[0] - h * qd[0], q[1] - h * qd[1]))
        for i in range(4):
            assert abs((jp[i] - jm[i]) / (2 * h) - jd[i]) < 1e-6


def test_compute_all_terms_agrees_with_the_separate_functions():
    model = PlanarWamModel.from_params(DATASHEET_PARAMS)
    for q, qd, qdd in _states(6, 200):
        t = compute_all_terms(model, q, qd)
        jd = jacobian_dot(model, q, qd)
        assert t.x == pytest.approx(forward_kinematics(model, q), abs=1e-12)
        assert t.J == pytest.approx(jacobian(model, q), abs=1e-12)
        assert t.Jd_qd == pytest.approx(la.matvec(jd, qd), abs=1e-10)
        tau = la.add(la.matvec(t.M, qdd), la.add(la.add(t.Cqd, t.G), t.F))
        assert tau == pytest.approx(inverse_dynamics(model, q, qd, qdd), abs=1e-10)


def test_cartesian_dynamics_reproduce_forward_dynamics():
    """M_c Xdd + H = J^-T tau + F_ext along the forward dynamics, away from the singularity."""
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    rng = random.Random(7)
    checked = 0
    for q, qd, _ in _states(7, 400):
        if abs(la.det(jacobian(model, q))) < 0.05:
            continue
        tau = (rng.uniform(-20, 20), rng.uniform(-10, 10))
        f_ext = (rng.uniform(-30, 30), rng.uniform(-30, 30))
        t = compute_all_terms(model, q, qd)
        tau_ext = la.tmatvec(t.J, f_ext)
        qdd = forward_dynamics(model, q, qd, tau, tau_ext=tau_ext)
        xdd = la.add(la.matvec(t.J, qdd), t.Jd_qd)
        ct = cartesian_terms(t)
        lhs = la.add(la.matvec(ct.M_c, xdd), ct.H)
        rhs = la.add(la.tmatvec(ct.J_inv, tau), f_ext)
        assert lhs == pytest.approx(rhs, rel=1e-8, abs=1e-8)
        checked += 1
    assert checked > 200


def test_inverse_kinematics_round_trips_on_the_elbow_positive_branch():
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    rng = random.Random(8)
    for _ in range(300):
        q = (rng.uniform(-2.0, 2.0), rng.uniform(model.q2_singular + 0.1, 3.0))
        x = forward_kinematics(model, q)
        q2 = inverse_kinematics(model, x)
        assert q2[0] == pytest.approx(q[0], abs=1e-8)
        assert q2[1] == pytest.approx(q[1], abs=1e-8)


def test_paper_reference_poses():
    """The paper's start and phase switch: q about (-2.087, 2.304) at t = 0 and (-0.526, 1.932) at t = 2 s."""
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    q0 = inverse_kinematics(model, (-0.4691, 0.1193))
    q2 = inverse_kinematics(model, (0.1, 0.6))
    assert q0 == pytest.approx((-2.087, 2.304), abs=2e-3)
    assert q2 == pytest.approx((-0.526, 1.932), abs=3e-3)
    assert model.q2_singular == pytest.approx(0.2095, abs=1e-3)
    assert math.isclose(model.l1 + model.l2, 0.9047, abs_tol=1e-3)
