"""The friction the pipeline hands the controllers: the nominal friction at the estimated rate, its dry part's
sign slewed so that a cycle's step stays at 2 F_s dt / slew."""

from __future__ import annotations

import itertools

import pytest

from wamrt.compensator.artifacts import resolve_params
from wamrt.control.base import ControlInput
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import ObserverOutput
from wamrt.model import PlanarWamModel
from wamrt.model.dynamics import compute_all_terms
from wamrt.model.linalg2 import Vec2
from wamrt.rt.pipeline import FRICTION_SLEW_S, ControlPipeline
from wamrt.trajectory import CartesianRef

MODEL = PlanarWamModel.from_params(resolve_params("identified"))
DT = 0.002
Q = (-0.55, 2.0)


class _Observer:
    """Reports a scripted rate estimate and no force."""

    name = "scripted"

    def __init__(self, rates: list[Vec2]) -> None:
        self.rates = iter(rates)

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        pass

    def update(self, q: Vec2, tau: Vec2, dt: float, dtau: Vec2 = (0.0, 0.0)) -> ObserverOutput:
        return ObserverOutput(next(self.rates), (0.0, 0.0), (0.0, 0.0), q)

    def gains(self) -> dict[str, list[float]]:
        return {}


class _FrictionOut:
    """A controller whose torque is the friction it is given."""

    name = "friction-out"

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        pass

    def update(self, inp: ControlInput) -> Vec2:
        return inp.friction

    def deactivate(self) -> None:
        pass


def _frictions(rates: list[Vec2], slew: float) -> list[Vec2]:
    pipe = ControlPipeline(MODEL, _Observer(rates), _FrictionOut(), None, blend_s=0.0, friction_slew_s=slew)
    imp = ImpedanceParams((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))
    ref = CartesianRef((0.0, 0.5), (0.0, 0.0), (0.0, 0.0))
    out = []
    for _ in rates:
        est, terms = pipe.estimate(Q, DT)
        out.append(pipe.control(0.0, DT, Q, est, terms, ref, imp))
    return out


def _max_step(v: list[Vec2]) -> float:
    return max(max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in itertools.pairwise(v))


# an estimate that hovers around zero, flipping sign every cycle, then a reversal
RATES = [(1e-3 * (-1) ** k, -1e-3 * (-1) ** k) for k in range(20)] + [
    (0.05 - 0.01 * k, 0.05) for k in range(12)
]


def test_the_dry_friction_flips_over_two_cycles_at_500_hz() -> None:
    fs = max(MODEL.params.fs1, MODEL.params.fs2)
    steps = _max_step(_frictions(RATES, FRICTION_SLEW_S))
    assert steps <= 2.0 * fs * DT / FRICTION_SLEW_S + 1e-3
    assert steps < 1.5  # the daemon's bumpless-switch bound is 2 N m per cycle, for everything together


def test_without_the_slew_it_steps_by_twice_the_static_friction() -> None:
    """What the slew fixes: sgn(qd_hat) flips the feed-forward by 2 F_s in one cycle (2.6 N m on q2)."""
    assert _max_step(_frictions(RATES, 0.0)) == pytest.approx(2.0 * MODEL.params.fs2, rel=0.02)


def test_a_steady_rate_gets_the_nominal_friction() -> None:
    rates = [(0.3, -0.2)] * 10
    got = _frictions(rates, FRICTION_SLEW_S)[-1]
    want = compute_all_terms(MODEL, Q, (0.3, -0.2)).F
    assert got == pytest.approx(want, abs=1e-12)


def test_a_held_joint_is_compensated_along_its_reference() -> None:
    """The observer holds both joints at rest (rate exactly 0) while the reference starts to move: the dry
    friction is compensated in the reference's joint direction (after the slew), not left at zero."""
    from wamrt.model import linalg2 as la
    from wamrt.model.kinematics import jacobian

    pipe = ControlPipeline(
        MODEL, _Observer([(0.0, 0.0)] * 6), _FrictionOut(), None, blend_s=0.0, friction_slew_s=FRICTION_SLEW_S
    )
    imp = ImpedanceParams((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))
    qd_ref = (0.02, -0.03)
    ref = CartesianRef((0.0, 0.5), la.matvec(jacobian(MODEL, Q), qd_ref), (0.0, 0.0))
    out = []
    for _ in range(6):
        est, terms = pipe.estimate(Q, DT)
        out.append(pipe.control(0.0, DT, Q, est, terms, ref, imp))
    assert out[-1][0] == pytest.approx(MODEL.params.fs1, rel=1e-6)
    assert out[-1][1] == pytest.approx(-MODEL.params.fs2, rel=1e-6)
    assert _max_step(out) <= max(MODEL.params.fs1, MODEL.params.fs2) * 2.0 * DT / FRICTION_SLEW_S + 1e-9


class _HeldObserver(_Observer):
    """Scripted rates, with the HOSM observer's ``held`` and ``free_motion`` flags."""

    def __init__(self, rates: list[Vec2], held: Vec2, free_motion: bool) -> None:
        super().__init__(rates)
        self.held = held
        self.free_motion = free_motion


def _run(pipe: ControlPipeline, qd_ref: Vec2, n: int) -> list[Vec2]:
    from wamrt.model import linalg2 as la
    from wamrt.model.kinematics import jacobian

    imp = ImpedanceParams((2.0, 0.0, 0.0, 2.0), (40.0, 0.0, 0.0, 40.0), (200.0, 0.0, 0.0, 200.0))
    ref = CartesianRef((0.0, 0.5), la.matvec(jacobian(MODEL, Q), qd_ref), (0.0, 0.0))
    out = []
    for _ in range(n):
        est, terms = pipe.estimate(Q, DT)
        out.append(pipe.control(0.0, DT, Q, est, terms, ref, imp))
    return out


def test_after_a_start_at_rest_the_estimates_sign_does_not_choose_the_direction() -> None:
    """A joint at rest reads +-1e-5 rad/s, not 0: after ``start_from`` its dry friction follows the
    reference (+ on q1, - on q2) rather than that sign (- on q1, + on q2), until it has moved."""
    tiny = [(-1e-5, 1e-5)] * 6
    pipe = ControlPipeline(MODEL, _Observer(tiny), _FrictionOut(), None, blend_s=0.0)
    pipe.start_from((0.0, 0.0))
    out = _run(pipe, (0.02, -0.03), 6)
    assert out[-1][0] > 0.9 * MODEL.params.fs1 and out[-1][1] < -0.9 * MODEL.params.fs2
    # Without a start at rest (a running controller) the estimate's sign still rules: the relay.
    pipe = ControlPipeline(MODEL, _Observer(list(tiny)), _FrictionOut(), None, blend_s=0.0)
    out = _run(pipe, (0.02, -0.03), 6)
    assert out[-1][0] < 0.0 and out[-1][1] > 0.0


def test_at_a_free_start_a_held_joint_follows_its_reference() -> None:
    """q2 stopped again, its estimate still +1e-5 rad/s, the reference going the other way: while the daemon
    marks the task's start free (``free_start``) the held joint is compensated along the reference; in the
    task at large (contact possible), by the estimate's sign."""
    rates = [(0.2, 1e-5)] * 6
    free = ControlPipeline(MODEL, _HeldObserver(rates, (False, True), True), _FrictionOut(), None, 0.0)
    free.free_start = True
    assert _run(free, (0.2, -0.05), 6)[-1][1] < -0.9 * MODEL.params.fs2
    task = ControlPipeline(MODEL, _HeldObserver(list(rates), (False, True), False), _FrictionOut(), None, 0.0)
    assert _run(task, (0.2, -0.05), 6)[-1][1] > 0.9 * MODEL.params.fs2
