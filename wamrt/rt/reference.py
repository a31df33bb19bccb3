"""The daemon's reference: the paper scenario run in a loop, joined smoothly to wherever the arm is.

On activation at scenario time 0 from tool position x_now: an approach quintic from x_now to the paper's
start point (at rest), then the paper trajectory (``t_paper`` s), then a quintic return to the start, and
again. World frame x-z, m, s.
"""

from __future__ import annotations

import math

from wamrt.model.linalg2 import Vec2
from wamrt.trajectory import CartesianRef, PaperTrajectory, quintic


def _eval(c: tuple[float, ...], t: float) -> tuple[float, float, float]:
    p = ((((c[5] * t + c[4]) * t + c[3]) * t + c[2]) * t + c[1]) * t + c[0]
    v = (((5.0 * c[5] * t + 4.0 * c[4]) * t + 3.0 * c[3]) * t + 2.0 * c[2]) * t + c[1]
    a = ((20.0 * c[5] * t + 12.0 * c[4]) * t + 6.0 * c[3]) * t + 2.0 * c[2]
    return p, v, a


class _Segment:
    """A rest-to-state quintic per axis over ``duration`` s."""

    def __init__(self, start: CartesianRef, end: CartesianRef, duration: float) -> None:
        self.duration = duration
        self.cx = quintic(start.x[0], start.xd[0], start.xdd[0], end.x[0], end.xd[0], end.xdd[0], duration)
        self.cz = quintic(start.x[1], start.xd[1], start.xdd[1], end.x[1], end.xd[1], end.xdd[1], duration)

    def sample(self, t: float) -> CartesianRef:
        t = min(max(t, 0.0), self.duration)
        px, vx, ax = _eval(self.cx, t)
        pz, vz, az = _eval(self.cz, t)
        return CartesianRef((px, pz), (vx, vz), (ax, az))


class LoopingReference:
    """approach -> paper (t_paper s) -> return -> paper -> ..."""

    def __init__(
        self,
        x_now: Vec2,
        trajectory: PaperTrajectory | None = None,
        t_paper: float = 10.0,
        speed: float = 0.1,
    ) -> None:
        self.traj = trajectory or PaperTrajectory()
        self.sampler = self.traj.sampler()
        self.t_paper = t_paper
        start = self.sampler.sample(0.0)
        rest_now = CartesianRef(x_now, (0.0, 0.0), (0.0, 0.0))
        d = math.dist(x_now, start.x)
        self.approach = _Segment(rest_now, start, max(0.5, 1.875 * d / speed))
        end = self.sampler.sample(t_paper)
        self.back = _Segment(end, start, max(1.0, 1.875 * math.dist(end.x, start.x) / speed))
        self.cycle_s = t_paper + self.back.duration

    def sample(self, t: float) -> tuple[CartesianRef, float]:
        """The reference at time t since activation, and the paper's own time (-1 outside the paper run)."""
        if t < self.approach.duration:
            return self.approach.sample(t), -1.0
        u = (t - self.approach.duration) % self.cycle_s
        if u < self.t_paper:
            return self.sampler.sample(u), u
        return self.back.sample(u - self.t_paper), -1.0
