"""The daemon's reference: the paper scenario run in a loop, joined smoothly to wherever the arm is.

On activation at scenario time 0 with the arm at rest at joint angles q_now:

1. approach (unless ``approach=False``: the arm is then at the paper's start and the paper begins at 0):
   a rest-to-rest quintic *in joint space* from q_now to the paper's start pose (inverse
   kinematics, elbow-positive branch);
2. the paper trajectory (``t_paper`` s, Cartesian);
3. stop: a short Cartesian quintic from the paper's end state (position, velocity, acceleration) to rest a
   little further along, ``STOP_S`` s;
4. return: a rest-to-rest joint-space quintic from there back to the paper's start pose; then 2-4 again.

Why the free-space segments are joint-space quintics: a rest-to-rest quintic moves each joint
monotonically (its rate is zero only at the two ends), so no joint creeps through a reversal under
stiction, where it would stick while the reference moves on and break away with a jolt. A Cartesian line
from the WAM's home pose to the paper's start reverses q1 half-way, and a Cartesian quintic that inherits
the paper's end acceleration (0.16 m/s^2 along z) over a 12 s return climbs 0.28 m and reverses q2 near
the stretched arm. The segments' Cartesian reference is exact: x = FK(q), xd = J qd, xdd = J qdd + Jd qd.

World frame x-z, m, s; joint angles rad.
"""

from __future__ import annotations

from wamrt.model import linalg2 as la
from wamrt.model.ik import inverse_kinematics
from wamrt.model.kinematics import forward_kinematics, jacobian, jacobian_dot
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.trajectory import CartesianRef, PaperTrajectory, quintic
from wamrt.values import Value
from wamrt.wire.modes import Phase

JOINT_SPEED = 0.5
"""Peak joint rate of the approach and return segments, rad/s."""
STOP_S = 1.0
"""Duration of the stop segment after the paper's motion, s."""
MIN_MOVE_S = 1.0
"""Shortest approach or return, s."""


def _eval(c: tuple[float, ...], t: float) -> tuple[float, float, float]:
    p = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1]
    a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2]
    return p, v, a


class _CartesianSegment:
    """A quintic per world axis from one state to another over ``duration`` s."""

    def __init__(self, start: CartesianRef, end: CartesianRef, duration: float) -> None:
        self.duration = duration
        self.cx = quintic(start.x[0], start.xd[0], start.xdd[0], end.x[0], end.xd[0], end.xdd[0], duration)
        self.cz = quintic(start.x[1], start.xd[1], start.xdd[1], end.x[1], end.xd[1], end.xdd[1], duration)

    def sample(self, t: float) -> CartesianRef:
        t = min(max(t, 0.0), self.duration)
        px, vx, ax = _eval(self.cx, t)
        pz, vz, az = _eval(self.cz, t)
        return CartesianRef((px, pz), (vx, vz), (ax, az))


class JointSegment:
    """A rest-to-rest quintic per joint from ``q0`` to ``q1`` (rad), sampled as a Cartesian reference."""

    def __init__(self, model: PlanarWamModel, q0: Vec2, q1: Vec2, speed: float) -> None:
        self.model = model
        span = max(abs(q1[0] - q0[0]), abs(q1[1] - q0[1]))
        # A rest-to-rest quintic's peak rate is 1.875 span / duration.
        self.duration = max(MIN_MOVE_S, 1.875 * span / speed)
        self.c0 = quintic(q0[0], 0.0, 0.0, q1[0], 0.0, 0.0, self.duration)
        self.c1 = quintic(q0[1], 0.0, 0.0, q1[1], 0.0, 0.0, self.duration)

    def joints(self, t: float) -> tuple[Vec2, Vec2, Vec2]:
        """q (rad), qd (rad/s), qdd (rad/s^2) at t s into the segment."""
        t = min(max(t, 0.0), self.duration)
        p0, v0, a0 = _eval(self.c0, t)
        p1, v1, a1 = _eval(self.c1, t)
        return (p0, p1), (v0, v1), (a0, a1)

    def sample(self, t: float) -> CartesianRef:
        q, qd, qdd = self.joints(t)
        J = jacobian(self.model, q)
        xd = la.matvec(J, qd)
        xdd = la.add(la.matvec(J, qdd), la.matvec(jacobian_dot(self.model, q, qd), qd))
        return CartesianRef(forward_kinematics(self.model, q), xd, xdd)


class ReferenceSample(Value):
    """The reference at one instant (a value class: ``wamrt.values``)."""

    FIELDS = ("ref", "paper_t", "phase", "joint")

    ref: CartesianRef
    """The tool point reference (world x-z; m, m/s, m/s^2)."""
    paper_t: float
    """The paper's own time, s (-1 outside the paper's motion; slower than t when the motion is scaled)."""
    phase: Phase
    """The segment (approach, paper, stop, return)."""
    joint: tuple[Vec2, Vec2, Vec2] | None
    """(q, qd, qdd) of a joint-space segment (rad, rad/s, rad/s^2), else None."""

    def __init__(
        self, ref: CartesianRef, paper_t: float, phase: Phase, joint: tuple[Vec2, Vec2, Vec2] | None
    ) -> None:
        self.ref = ref
        self.paper_t = paper_t
        self.phase = phase
        self.joint = joint


class LoopingReference:
    """approach -> paper (t_paper s) -> stop -> return -> paper -> stop -> return -> ...

    Each joint-space move starts from the arm's measured pose (``sample``'s ``q_now`` when the move begins),
    not from the Cartesian reference's end point: after the stop the arm rests where the surface holds it,
    short of a reference that the paper puts 2 cm inside the body, and a move from the reference's pose
    would start with that error, pulling against the friction it is meant to overcome.
    """

    def __init__(
        self,
        model: PlanarWamModel,
        q_now: Vec2,
        trajectory: PaperTrajectory | None = None,
        t_paper: float = 10.0,
        speed: float = JOINT_SPEED,
        approach: bool = True,
        time_scale: float = 1.0,
    ) -> None:
        if not 0.0 < time_scale <= 1.0:
            raise ValueError(f"time_scale must be within (0, 1], got {time_scale}")
        self.model = model
        self.speed = speed
        self.traj = trajectory or PaperTrajectory()
        self.sampler = self.traj.sampler()
        self.k = time_scale
        """The paper's motion runs at this fraction of its own speed (its t_paper s last t_paper / k)."""
        self.t_paper = t_paper / time_scale
        """How long the paper's motion lasts here, s."""
        self._t_paper_own = t_paper
        start = self.sampler.sample(0.0)
        self.q_start = inverse_kinematics(model, start.x, elbow_positive=True)
        self.approach = JointSegment(model, q_now, self.q_start, speed)
        end = self._paper(self.t_paper)
        # Rest after STOP_S where a constant deceleration from the end velocity would stop (half the
        # distance the end velocity alone would cover); the quintic also absorbs the end acceleration.
        rest = la.add(end.x, la.scale(0.5 * STOP_S, end.xd))
        self.stop = _CartesianSegment(end, CartesianRef(rest, (0.0, 0.0), (0.0, 0.0)), STOP_S)
        self._approach = approach
        """False: the arm starts at the paper's start pose, the paper's motion at t = 0 (no approach)."""
        self._cycle0 = self.approach.duration if approach else 0.0
        """Start of the current paper run, s since activation."""
        self.back: JointSegment | None = None
        """The current return move (built when it begins)."""

    def _paper(self, u: float) -> CartesianRef:
        """The paper's motion u s into its (scaled) run."""
        k = self.k
        if k == 1.0:
            return self.sampler.sample(u)
        r = self.sampler.sample(u * k)
        return CartesianRef(r.x, la.scale(k, r.xd), la.scale(k * k, r.xdd))

    def sample(self, t: float, q_now: Vec2) -> ReferenceSample:
        """The reference at time t (s since activation, never decreasing), the arm at ``q_now`` (rad)."""
        if self._approach and t < self.approach.duration:
            return ReferenceSample(self.approach.sample(t), -1.0, Phase.APPROACH, self.approach.joints(t))
        u = t - self._cycle0
        if u < self.t_paper:
            return ReferenceSample(self._paper(u), u * self.k, Phase.PAPER, None)
        u -= self.t_paper
        if u < STOP_S:
            return ReferenceSample(self.stop.sample(u), -1.0, Phase.STOP, None)
        u -= STOP_S
        if self.back is None:
            self.back = JointSegment(self.model, q_now, self.q_start, self.speed)
        back = self.back
        if u >= back.duration:  # the next paper run
            self._cycle0 += self.t_paper + STOP_S + back.duration
            self.back = None
            return self.sample(t, q_now)
        return ReferenceSample(back.sample(u), -1.0, Phase.RETURN, back.joints(u))


def peak_speeds(
    model: PlanarWamModel, trajectory: PaperTrajectory, t_paper: float, dt: float = 0.002
) -> Vec2:
    """The highest elbow and tool speeds (m/s) along the paper's motion at its own timing: what the safety
    puck watches (the elbow axis at l1 |qd1|, the tool point), with the joints of the elbow-positive inverse
    kinematics. Sampled every ``dt`` s; evaluate once, not in the loop."""
    sampler = trajectory.sampler()
    elbow = tool = 0.0
    for i in range(round(t_paper / dt) + 1):
        r = sampler.sample(i * dt)
        q = inverse_kinematics(model, r.x, elbow_positive=True)
        qd = la.solve(jacobian(model, q), r.xd)
        elbow = max(elbow, model.l1 * abs(qd[0]))
        tool = max(tool, la.norm(r.xd))
    return elbow, tool
