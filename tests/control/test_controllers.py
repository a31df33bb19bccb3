"""Controllers against analytic cases on the exact model (no emulator)."""

from __future__ import annotations

import itertools
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wamrt.config import ConfigError
from wamrt.control.base import ControlInput
from wamrt.control.factory import CONTROLLER_NAMES, make_controller
from wamrt.control.gravity import GravityController
from wamrt.control.id_impedance import IdImpedanceController
from wamrt.control.impedance import ImpedanceParams, impedance_error
from wamrt.control.position import PositionController
from wamrt.control.settings import SmcImpedanceSettings
from wamrt.control.smc_impedance import SmcImpedanceController, switching_term
from wamrt.model import (
    DATASHEET_PARAMS,
    TRUE_PARAMS,
    PlanarWamModel,
    compute_all_terms,
    forward_dynamics,
    inverse_kinematics,
)
from wamrt.model import linalg2 as la
from wamrt.trajectory import PaperTrajectory

TRUE = PlanarWamModel.from_params(TRUE_PARAMS)
SMOOTH = PlanarWamModel.from_params(TRUE_PARAMS.with_(fc1=0.0, fc2=0.0))
"""Exact-model cases use viscous friction only: Coulomb friction switches inside a control period."""
DATASHEET = PlanarWamModel.from_params(DATASHEET_PARAMS)
IMP = ImpedanceParams()
DT = 0.002


def _simulate(controller, plant, nominal, t_end, f_ext=(0.0, 0.0), q_offset=(0.0, 0.0), t0=0.5):
    """Joint-space plant integrated exactly enough (semi-implicit Euler, 20 substeps per control period)
    with a constant external force f_ext (N) on the tool; the controller gets exact q, qd and f_ext.
    Returns lists of (t, I_e, sw, tau)."""
    sampler = PaperTrajectory().sampler()
    ref = sampler.sample(t0)
    q = inverse_kinematics(TRUE, ref.x)
    q = (q[0] + q_offset[0], q[1] + q_offset[1])
    qd = (0.0, 0.0)
    out = []
    n_sub = 20
    h = DT / n_sub
    t = t0
    first = True
    while t < t0 + t_end - 1e-12:
        ref = sampler.sample(t)
        terms = compute_all_terms(nominal, q, qd)
        inp = ControlInput(t, DT, q, qd, f_ext, ref, terms, IMP)
        if first:
            controller.activate(inp, (0.0, 0.0))
            first = False
        tau = controller.update(inp)
        pt = compute_all_terms(plant, q, qd)
        tau_ext = la.tmatvec(pt.J, f_ext)
        qdd = forward_dynamics(plant, q, qd, tau, tau_ext=tau_ext)
        xdd = la.add(la.matvec(pt.J, qdd), pt.Jd_qd)
        xd = la.matvec(pt.J, qd)
        ie = impedance_error(IMP, pt.x, xd, xdd, ref.x, ref.xd, ref.xdd, f_ext)
        sw = getattr(controller, "switching", (0.0, 0.0))
        out.append((t, ie, sw, tau))
        for _ in range(n_sub):
            qdd = forward_dynamics(plant, q, qd, tau, tau_ext=tau_ext)
            qd = (qd[0] + h * qdd[0], qd[1] + h * qdd[1])
            q = (q[0] + h * qd[0], q[1] + h * qd[1])
        t += DT
    return out


@pytest.mark.parametrize("make", [lambda: SmcImpedanceController(), IdImpedanceController])
@pytest.mark.parametrize("f_ext", [(0.0, 0.0), (-5.0, 2.0)])
def test_exact_model_realises_target_impedance(make, f_ext):
    """Exact model, exact states and force: the commanded acceleration is realised, so I_e = 0 even while
    an initial position error decays through the target dynamics."""
    c = make()
    out = _simulate(c, SMOOTH, SMOOTH, 0.5, f_ext=f_ext, q_offset=(0.02, -0.03))
    worst = max(max(abs(r[1][0]), abs(r[1][1])) for r in out)
    settled = max(max(abs(r[1][0]), abs(r[1][1])) for r in out[50:])
    if isinstance(c, IdImpedanceController):
        assert worst < 1e-6
    else:
        # s integrates I_e over the whole period, the sampled I_e does not: the sliding term answers the
        # zero-order hold's O(dt^2)-per-period residual with an O(dt) correction (tens of mN here).
        assert worst < 0.2
        assert settled < 0.08


def test_smc_sliding_variable_stays_zero_on_exact_model():
    # The exact implicit step (horizon 1) removes s every period; the default (horizon 5) removes it
    # over five periods, so its residual from the discretisation drift is about five times larger.
    for horizon, bound in ((1.0, 1e-4), (5.0, 5e-4)):
        c = SmcImpedanceController(SmcImpedanceSettings(horizon=horizon))
        _simulate(c, SMOOTH, SMOOTH, 0.3, q_offset=(0.02, -0.03))
        assert max(abs(c.s[0]), abs(c.s[1])) < bound, horizon


def test_smc_with_wrong_model_beats_id_with_wrong_model():
    """Datasheet model against the true plant (no observer, so the model error of about 4 m/s^2 must be
    covered by K_g): the sliding term removes most of the model error's I_e."""
    smc = _simulate(SmcImpedanceController(SmcImpedanceSettings(K_g=(8.0, 8.0))), TRUE, DATASHEET, 1.0)
    idc = _simulate(IdImpedanceController(), TRUE, DATASHEET, 1.0)

    def rms(rows, axis):
        vals = [r[1][axis] for r in rows[len(rows) // 2 :]]
        return math.sqrt(sum(v * v for v in vals) / len(vals))

    for axis in (0, 1):
        assert rms(smc, axis) < 0.5 * rms(idc, axis)


def test_gravity_controller_equals_g():
    q, qd = (-0.5, 1.9), (0.3, -0.2)
    terms = compute_all_terms(DATASHEET, q, qd)
    inp = ControlInput(0.0, DT, q, qd, (1.0, 2.0), PaperTrajectory().sample(0.0), terms, IMP, (0.5, 0.5))
    assert GravityController().update(inp) == terms.G
    assert make_controller("idle").update(inp) == (0.0, 0.0)


@settings(max_examples=200, deadline=None)
@given(
    s=st.floats(-10.0, 10.0),
    k=st.floats(0.0, 50.0),
    mode=st.sampled_from(["sign", "boundary", "implicit"]),
)
def test_switching_bounded_by_gain(s, k, mode):
    v = switching_term(s, k, mode, 0.005, DT, 1.0)
    assert abs(v) <= k + 1e-12
    if s != 0.0 and k > 0.0:
        assert math.copysign(1.0, v) == math.copysign(1.0, s) or v == 0.0


def test_implicit_switching_has_no_sign_chatter():
    """Model error gives a persistent disturbance: the sign law flips every few cycles, the implicit law
    settles on the equivalent control without reversing sign."""

    def flips(mode):
        c = SmcImpedanceController(SmcImpedanceSettings(K_g=(8.0, 8.0), switching=mode))
        out = _simulate(c, TRUE, DATASHEET, 1.0)
        tail = out[len(out) // 2 :]
        n = 0
        for axis in (0, 1):
            for a, b in itertools.pairwise(tail):
                if a[2][axis] * b[2][axis] < 0.0:
                    n += 1
        return n

    assert flips("sign") > 50
    assert flips("implicit") <= 2


def test_smc_activation_is_bumpless():
    """With s seeded to 0 the first command equals the inverse-dynamics law's."""
    sampler = PaperTrajectory().sampler()
    ref = sampler.sample(3.0)
    q = inverse_kinematics(TRUE, ref.x)
    qd = (0.4, -0.3)
    terms = compute_all_terms(DATASHEET, q, qd)
    inp = ControlInput(3.0, DT, q, qd, (-3.0, 0.5), ref, terms, IMP, (0.1, -0.2))
    smc = SmcImpedanceController()
    smc.activate(inp, (0.0, 0.0))
    assert smc.s == (0.0, 0.0)
    a = smc.update(inp)
    b = IdImpedanceController().update(inp)
    assert a == pytest.approx(b, abs=1e-9)


def test_position_controller_tracks_on_exact_model():
    c = PositionController()
    out = _simulate(c, SMOOTH, SMOOTH, 0.6, q_offset=(0.02, -0.03))
    e = c.position_error
    assert max(abs(e[0]), abs(e[1])) < 1e-4
    assert len(out) == 300


def test_factory_names_and_errors():
    for name in CONTROLLER_NAMES:
        assert make_controller(name, TRUE, {}).name == name
    c = make_controller("smc", TRUE, {"smc": {"K_g": [1.0, 3.0], "switching": "sign"}})
    assert isinstance(c, SmcImpedanceController)
    assert c.settings.K_g == (1.0, 3.0)
    with pytest.raises(ConfigError, match="unknown controller 'pid'"):
        make_controller("pid", TRUE, {})
    with pytest.raises(ConfigError, match=r"controller\.smc\.Kg"):
        make_controller("smc", TRUE, {"smc": {"Kg": 1.0}})
    with pytest.raises(ConfigError, match=r"controller\.foo"):
        make_controller("smc", TRUE, {"foo": {}})
    with pytest.raises(ConfigError, match="switching"):
        make_controller("smc", TRUE, {"smc": {"switching": "bang"}})
    with pytest.raises(ConfigError, match="K_g"):
        make_controller("smc", TRUE, {"smc": {"K_g": [-1.0, 1.0]}})


def test_smc_with_eq29_cancels_the_observers_injection():
    """``observer_injection`` (the paper's Eq. 29) subtracts the Cartesian image J w of the observer's
    injection w from the commanded acceleration: the torque changes by -J^T M_c J w = -M w, and by nothing
    without the option."""
    sampler = PaperTrajectory().sampler()
    ref = sampler.sample(3.0)
    q = inverse_kinematics(TRUE, ref.x)
    qd = (0.4, -0.3)
    terms = compute_all_terms(DATASHEET, q, qd)
    w = (1.5, -0.7)  # rad/s^2
    base = ControlInput(3.0, DT, q, qd, (-3.0, 0.5), ref, terms, IMP, (0.1, -0.2))
    with_w = ControlInput(3.0, DT, q, qd, (-3.0, 0.5), ref, terms, IMP, (0.1, -0.2), None, w)
    assert with_w.with_f_ext((-3.0, 0.5)).injection == w

    def torque(settings: SmcImpedanceSettings, inp: ControlInput) -> tuple[float, float]:
        smc = SmcImpedanceController(settings)
        smc.activate(base, (0.0, 0.0))
        return smc.update(inp)

    eq29 = SmcImpedanceSettings(observer_injection=True)
    assert torque(SmcImpedanceSettings(), with_w) == torque(SmcImpedanceSettings(), base)
    diff = la.sub(torque(eq29, with_w), torque(eq29, base))
    m = terms.M
    assert diff == pytest.approx((-(m[0] * w[0] + m[1] * w[1]), -(m[2] * w[0] + m[3] * w[1])), rel=1e-9)
