"""The joint friction the controllers compensate each cycle: relay friction compensation on the estimated
rate, with the dry part's sign slewed and a joint at rest given its reference's direction.

The nominal friction is F_v qd_hat + F_dry(qd_hat) sgn(qd_hat): at a reversal, or on a joint at rest, the
estimate's sign flips and the torque with it, which is what breaks stiction. Three refinements (why each:
docs/design.md, "The friction feed-forward"):

- the dry part's sign moves from -1 to +1 in at least ``slew_s`` instead of in one cycle, which bounds a
  cycle's torque step to 2 F_s dt / slew (0.52 N m on q2 at 500 Hz instead of 2.6); 0: the plain sgn;
- after a start at rest (:meth:`FrictionFeedforward.from_rest`) a joint counts as at rest until its
  estimated rate first leaves +-``REST_RATE``, and a joint at rest is compensated in the direction its
  reference starts to move (the estimate of a joint at rest is +-1e-5 rad/s of the observer's own dynamics,
  and its sign pushed F_s the wrong way);
- in a task's first moments from rest in known free space (``free_start``), a joint the observer finds
  stuck counts as at rest too.

Units: rad/s, N m; the reference velocity is the tool's (world x-z, m/s).
"""

from __future__ import annotations

from wamrt.model import linalg2 as la
from wamrt.model.cartesian import damped_inverse
from wamrt.model.dynamics import DynamicsTerms, friction_with_sign, slewed_sign
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel

FRICTION_SLEW_S = 0.004
"""Default ``FrictionFeedforward.slew_s``, s."""
REF_RATE_MIN = 1e-3
"""A reference joint rate below this (rad/s) gives a joint at rest no friction direction."""
REST_RATE = 1e-3
"""After a start at rest, a joint whose estimated rate has not yet left +-this (rad/s) counts as at rest."""


class FrictionFeedforward:
    """The friction torque a controller compensates (``ControlInput.friction``), one arm."""

    def __init__(self, model: PlanarWamModel, slew_s: float = FRICTION_SLEW_S) -> None:
        self.model = model
        self.slew_s = slew_s
        self._sign: Vec2 = (0.0, 0.0)
        self._at_rest = (False, False)

    def reset(self) -> None:
        """Forget the slewed signs (the observer restarted)."""
        self._sign = (0.0, 0.0)

    def from_rest(self) -> None:
        """The arm starts at rest: both joints count as at rest until they move."""
        self._at_rest = (True, True)

    def torque(
        self,
        dt: float,
        terms: DynamicsTerms,
        qd: Vec2,
        ref_xd: Vec2,
        stuck: tuple[bool, bool],
        free_start: bool,
    ) -> Vec2:
        """The friction to compensate this cycle (N m) at estimated rates qd (rad/s)."""
        if self.slew_s <= 0.0:
            return terms.F
        step = 2.0 * dt / self.slew_s
        w0, w1 = qd
        r0, r1 = self._at_rest
        if r0 and not -REST_RATE < w0 < REST_RATE:
            r0 = False
        if r1 and not -REST_RATE < w1 < REST_RATE:
            r1 = False
        self._at_rest = (r0, r1)
        if free_start:
            r0 = r0 or stuck[0]
            r1 = r1 or stuck[1]
        if r0:
            w0 = 0.0
        if r1:
            w1 = 0.0
        if w0 == 0.0 or w1 == 0.0:
            jd = abs(la.det(terms.J))
            ji = damped_inverse(terms.J, 0.0 if jd > 1e-3 else 0.05)
            wr = la.matvec(ji, ref_xd)
            if w0 == 0.0 and abs(wr[0]) > REF_RATE_MIN:
                w0 = wr[0]
            if w1 == 0.0 and abs(wr[1]) > REF_RATE_MIN:
                w1 = wr[1]
        sg = self._sign
        sg = (slewed_sign(sg[0], w0, step), slewed_sign(sg[1], w1, step))
        self._sign = sg
        return friction_with_sign(self.model, qd, sg)
