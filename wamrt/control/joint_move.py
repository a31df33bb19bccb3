"""Joint-space moves between runs of the task (the daemon's approach and return), as libbarrett's ``moveTo``.

Joint PD around a model feed-forward, tracking a joint reference (q_r, qd_r, qdd_r) set by the caller each
cycle (rad, rad/s, rad/s^2):

    tau = M qdd_r + C qd_hat + G + dtau + K_p (q_r - q) + K_d (qd_r - qd_hat) + F      (N m)

with F the nominal friction along w = qd_r + lambda (q_r - q), the reference's rate corrected toward the
reference (``wamrt.model.dynamics.friction_along``): its dry part acts in the direction the joint should
move, including a joint that lags its reference or sits in stiction at the start or the end of a move,
so it breaks away as soon as its reference moves instead of after its error has grown. The estimated
external force is not cancelled: a move is not an interaction task.

Why the daemon does not move the arm with the Cartesian impedance controllers: near the WAM's home pose the
tool is 0.2 m from the shoulder and M_c = J^-T M J^-1 is poorly conditioned, so a Cartesian law swings q1 to
follow a reference that q2 should follow; and a slow joint under a Cartesian law lags (its share of the
Cartesian error goes to the faster joint) until it breaks away from stiction with a jolt. A joint-space law
gives each joint its own error, with gains in N m/rad: a computed-torque law (M omega^2) would give the
light forearm (M_22 ~ 0.04 kg m^2) too little stiffness to overcome a few hundredths of a N m of friction
the model misses.
"""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.settings import JointMoveSettings
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import friction_along
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


class JointMoveController:
    """Joint PD with model feed-forward on the joint reference in ``target`` (module docstring)."""

    name = "move"

    def __init__(self, model: PlanarWamModel, settings: JointMoveSettings | None = None) -> None:
        self.model = model
        st = self.settings = settings or JointMoveSettings()
        # The settings as native attributes: the law reads them every cycle.
        self._k_p: Vec2 = st.K_p
        self._k_d: Vec2 = st.K_d
        self.friction_on: bool = st.friction
        """Compensate the friction this cycle (the settings' ``friction``, unless the caller turns it off)."""
        self._band: float = st.friction_band
        self._lambda: float = st.friction_lambda
        self.target: tuple[Vec2, Vec2, Vec2] | None = None
        """(q_r rad, qd_r rad/s, qdd_r rad/s^2); None: keep the pose at activation."""
        self._pose: Vec2 = (0.0, 0.0)
        self.s: Vec2 = (0.0, 0.0)
        """No sliding variable (``Controller.s``)."""

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Remember the pose, kept while no target is set."""
        self._pose = inp.q

    def update(self, inp: ControlInput) -> Vec2:
        t = inp.terms
        k_p, k_d = self._k_p, self._k_d
        if self.target is None:
            q_r, qd_r, qdd_r = self._pose, (0.0, 0.0), (0.0, 0.0)
        else:
            q_r, qd_r, qdd_r = self.target
        e = la.sub(q_r, inp.q)
        ev = la.sub(qd_r, inp.qd)
        ma = la.matvec(t.M, qdd_r)
        tau0 = ma[0] + t.Cqd[0] + t.G[0] + inp.dtau[0] + k_p[0] * e[0] + k_d[0] * ev[0]
        tau1 = ma[1] + t.Cqd[1] + t.G[1] + inp.dtau[1] + k_p[1] * e[1] + k_d[1] * ev[1]
        if self.friction_on:
            lam = self._lambda
            w = (qd_r[0] + lam * e[0], qd_r[1] + lam * e[1])
            fr = friction_along(self.model, inp.qd, w, self._band)
            tau0 += fr[0]
            tau1 += fr[1]
        return (tau0, tau1)

    def deactivate(self) -> None:
        """Nothing to release."""
