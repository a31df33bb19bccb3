"""The daemon's looping reference: joint-space approach and return, the paper's motion, the stop."""

from __future__ import annotations

import itertools
import math

import pytest

from wamrt.model import PlanarWamModel
from wamrt.model.ik import inverse_kinematics
from wamrt.model.kinematics import forward_kinematics, jacobian
from wamrt.model.params import TRUE_PARAMS
from wamrt.rt.reference import STOP_S, LoopingReference, ReferenceSample
from wamrt.trajectory import PaperTrajectory
from wamrt.wire.modes import PHASES

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)
HOME = (-2.0, 3.13)
DT = 0.002


def _run(ref: LoopingReference, t_end: float) -> list[tuple[float, ReferenceSample]]:
    """Sample every cycle with an arm that follows the reference exactly (its pose: IK of the last sample)."""
    out: list[tuple[float, ReferenceSample]] = []
    q = HOME
    for k in range(round(t_end / DT)):
        t = k * DT
        s = ref.sample(t, q)
        q = inverse_kinematics(MODEL, s.ref.x)
        out.append((t, s))
    return out


def test_the_approach_is_a_monotone_joint_move_ending_at_the_papers_start() -> None:
    ref = LoopingReference(MODEL, HOME)
    samples = _run(ref, ref.approach.duration)
    assert {s.phase for _, s in samples} == {"approach"}
    rates = [s.joint[1] for _, s in samples]
    for i in (0, 1):
        signs = {math.copysign(1.0, r[i]) for r in rates if abs(r[i]) > 1e-9}
        assert len(signs) == 1, "a joint reverses during the approach"
        assert max(abs(r[i]) for r in rates) <= 0.5 + 1e-9
    q_start = inverse_kinematics(MODEL, PaperTrajectory().sample(0.0).x)
    end = ref.approach.joints(ref.approach.duration)
    assert end[0] == pytest.approx(q_start, abs=1e-9)
    assert end[1] == pytest.approx((0.0, 0.0), abs=1e-12)


def test_a_joint_segment_gives_the_exact_cartesian_reference() -> None:
    ref = LoopingReference(MODEL, HOME)
    for t in (0.1, 0.7, 1.9):
        s = ref.sample(t, HOME)
        q, qd, _ = s.joint
        assert s.ref.x == pytest.approx(forward_kinematics(MODEL, q), abs=1e-12)
        J = jacobian(MODEL, q)
        assert s.ref.xd == pytest.approx(
            (J[0] * qd[0] + J[1] * qd[1], J[2] * qd[0] + J[3] * qd[1]), abs=1e-12
        )
        # xdd against a central difference of xd
        a = ref.sample(t - 1e-5, HOME).ref.xd
        b = ref.sample(t + 1e-5, HOME).ref.xd
        assert s.ref.xdd == pytest.approx(((b[0] - a[0]) / 2e-5, (b[1] - a[1]) / 2e-5), abs=1e-5)


def test_phases_run_in_order_and_the_reference_is_continuous() -> None:
    ref = LoopingReference(MODEL, HOME)
    samples = _run(ref, ref.approach.duration + 2 * (10.0 + STOP_S + 6.0))
    phases = [s.phase for _, s in samples]
    order = [p for p, _ in itertools.groupby(phases)]
    assert order[:5] == ["approach", "paper", "stop", "return", "paper"]
    assert set(order) <= set(PHASES)
    for (_, a), (_, b) in itertools.pairwise(samples):
        assert math.dist(a.ref.x, b.ref.x) < 1.0 * DT  # no jumps (the tool moves at up to 0.5 m/s)
        assert math.dist(a.ref.xd, b.ref.xd) < 0.05, (a.phase, b.phase)


def test_the_return_starts_where_the_arm_is() -> None:
    """After the stop the arm rests short of the reference (the surface holds it): the return move starts
    from the measured pose, so its joint reference has no initial error."""
    ref = LoopingReference(MODEL, HOME)
    t_return = ref.approach.duration + 10.0 + STOP_S
    held = (-0.60, 2.42)
    s = ref.sample(t_return + 1e-6, held)
    assert s.phase == "return"
    assert s.joint[0] == pytest.approx(held, abs=1e-9)
    assert s.joint[1] == pytest.approx((0.0, 0.0), abs=1e-6)
