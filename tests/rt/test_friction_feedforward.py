"""The friction the controllers compensate (``wamrt.rt.friction_feedforward``): the nominal friction at the
estimated rate, its dry part's sign slewed so that a cycle's step stays at 2 F_s dt / slew, a joint at rest
given its reference's direction."""

from __future__ import annotations

import itertools

import pytest

from wamrt.compensator.artifacts import resolve_params
from wamrt.model import PlanarWamModel
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import compute_all_terms
from wamrt.model.kinematics import jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.rt.friction_feedforward import FRICTION_SLEW_S, FrictionFeedforward

MODEL = PlanarWamModel.from_params(resolve_params("identified"))
DT = 0.002
Q = (-0.55, 2.0)
NOT_STUCK = (False, False)


def _run(
    ff: FrictionFeedforward,
    rates: list[Vec2],
    qd_ref: Vec2 = (0.0, 0.0),
    stuck: tuple[bool, bool] = NOT_STUCK,
    free_start: bool = False,
) -> list[Vec2]:
    ref_xd = la.matvec(jacobian(MODEL, Q), qd_ref)
    return [ff.torque(DT, compute_all_terms(MODEL, Q, r), r, ref_xd, stuck, free_start) for r in rates]


def _max_step(v: list[Vec2]) -> float:
    return max(max(abs(a[0] - b[0]), abs(a[1] - b[1])) for a, b in itertools.pairwise(v))


# an estimate that hovers around zero, flipping sign every cycle, then a reversal
RATES = [(1e-3 * (-1) ** k, -1e-3 * (-1) ** k) for k in range(20)] + [
    (0.05 - 0.01 * k, 0.05) for k in range(12)
]


def test_the_dry_friction_flips_over_two_cycles_at_500_hz() -> None:
    fs = max(MODEL.params.fs1, MODEL.params.fs2)
    steps = _max_step(_run(FrictionFeedforward(MODEL, FRICTION_SLEW_S), RATES))
    # the slewed dry part, plus the viscous part's own step at RATES' largest change of rate (0.01 rad/s)
    viscous = max(MODEL.params.fv1, MODEL.params.fv2) * 0.01
    assert steps <= 2.0 * fs * DT / FRICTION_SLEW_S + viscous + 1e-3
    assert steps < 1.75  # the daemon's bumpless-switch bound is 2 N m per cycle, for everything together


def test_without_the_slew_it_steps_by_twice_the_static_friction() -> None:
    """What the slew fixes: sgn(qd_hat) flips the feed-forward by 2 F_s in one cycle (about 3 N m)."""
    assert _max_step(_run(FrictionFeedforward(MODEL, 0.0), RATES)) == pytest.approx(
        2.0 * max(MODEL.params.fs1, MODEL.params.fs2), rel=0.02
    )


def test_a_steady_rate_gets_the_nominal_friction() -> None:
    got = _run(FrictionFeedforward(MODEL), [(0.3, -0.2)] * 10)[-1]
    assert got == pytest.approx(compute_all_terms(MODEL, Q, (0.3, -0.2)).F, abs=1e-12)


def test_a_joint_at_rest_is_compensated_along_its_reference() -> None:
    """Both joints at rest (rate exactly 0) while the reference starts to move: the dry friction is
    compensated in the reference's joint direction (after the slew), not left at zero."""
    out = _run(FrictionFeedforward(MODEL), [(0.0, 0.0)] * 6, (0.02, -0.03))
    assert out[-1][0] == pytest.approx(MODEL.params.fs1, rel=1e-6)
    assert out[-1][1] == pytest.approx(-MODEL.params.fs2, rel=1e-6)
    assert _max_step(out) <= max(MODEL.params.fs1, MODEL.params.fs2) * 2.0 * DT / FRICTION_SLEW_S + 1e-9


def test_after_a_start_at_rest_the_estimates_sign_does_not_choose_the_direction() -> None:
    """A joint at rest reads +-1e-5 rad/s, not 0: after ``from_rest`` its dry friction follows the reference
    (+ on q1, - on q2) rather than that sign (- on q1, + on q2), until it has moved."""
    tiny = [(-1e-5, 1e-5)] * 6
    ff = FrictionFeedforward(MODEL)
    ff.from_rest()
    out = _run(ff, tiny, (0.02, -0.03))
    assert out[-1][0] > 0.9 * MODEL.params.fs1 and out[-1][1] < -0.9 * MODEL.params.fs2
    # Without a start at rest (a running controller) the estimate's sign still rules: the relay.
    out = _run(FrictionFeedforward(MODEL), tiny, (0.02, -0.03))
    assert out[-1][0] < 0.0 and out[-1][1] > 0.0


def test_once_moved_a_joint_no_longer_counts_as_at_rest() -> None:
    ff = FrictionFeedforward(MODEL)
    ff.from_rest()
    _run(ff, [(0.0, 0.05)] * 3, (0.02, -0.03))  # q2 leaves the rest band
    out = _run(ff, [(0.0, 1e-5)] * 6, (0.02, -0.03))
    assert out[-1][1] > 0.9 * MODEL.params.fs2  # its own (positive) sign again, not the reference's


def test_at_a_free_start_a_stuck_joint_follows_its_reference() -> None:
    """q2 stopped again, its estimate still +1e-5 rad/s, the reference going the other way: while the task's
    start is known free (``free_start``) the stuck joint is compensated along the reference; in the task at
    large (contact possible), by the estimate's sign."""
    rates = [(0.2, 1e-5)] * 6
    free = _run(FrictionFeedforward(MODEL), rates, (0.2, -0.05), (False, True), free_start=True)
    assert free[-1][1] < -0.9 * MODEL.params.fs2
    task = _run(FrictionFeedforward(MODEL), rates, (0.2, -0.05), (False, True), free_start=False)
    assert task[-1][1] > 0.9 * MODEL.params.fs2
