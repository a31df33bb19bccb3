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

from dataclasses import dataclass

from wamrt.control.base import ControlInput
from wamrt.model import linalg2 as la
from wamrt.model.dynamics import friction_along
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel


@dataclass(frozen=True, slots=True)
class JointMoveSettings:
    """Settings of the joint-space move (``[controller.move]``), per planar joint (q1 = WAM J2, q2 = J4)."""

    K_p: tuple[float, float] = (200.0, 60.0)
    """Stiffness, N m/rad (libbarrett's WAM defaults are 2500 / 500: these are softer, for people nearby)."""
    K_d: tuple[float, float] = (20.0, 3.0)
    """Damping, N m s/rad (damping ratio about 0.5 / 1 with the WAM's inertias)."""
    friction: bool = True
    """Compensate the nominal joint friction."""
    friction_band: float = 0.01
    """Rate of w over which the dry-friction compensation ramps through zero, rad/s."""
    friction_lambda: float = 20.0
    """Weight of the position error in w, 1/s."""

    def validate(self) -> None:
        if min(self.K_p) < 0.0 or min(self.K_d) < 0.0:
            raise ValueError(f"controller.move gains must be >= 0, got K_p={self.K_p}, K_d={self.K_d}")
        if not self.friction_band > 0.0:
            raise ValueError(f"controller.move.friction_band must be > 0, got {self.friction_band}")
        if self.friction_lambda < 0.0:
            raise ValueError(f"controller.move.friction_lambda must be >= 0, got {self.friction_lambda}")


class JointMoveController:
    """Joint PD with model feed-forward on the joint reference in ``target`` (module docstring)."""

    name = "move"

    def __init__(self, model: PlanarWamModel, settings: JointMoveSettings | None = None) -> None:
        self.model = model
        self.settings = settings or JointMoveSettings()
        self.settings.validate()
        self.target: tuple[Vec2, Vec2, Vec2] | None = None
        """(q_r rad, qd_r rad/s, qdd_r rad/s^2); None: hold the pose at activation."""
        self._hold: Vec2 = (0.0, 0.0)

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Remember the pose, held while no target is set."""
        self._hold = inp.q

    def update(self, inp: ControlInput) -> Vec2:
        st = self.settings
        t = inp.terms
        if self.target is None:
            q_r, qd_r, qdd_r = self._hold, (0.0, 0.0), (0.0, 0.0)
        else:
            q_r, qd_r, qdd_r = self.target
        e = la.sub(q_r, inp.q)
        ev = la.sub(qd_r, inp.qd)
        ma = la.matvec(t.M, qdd_r)
        tau0 = ma[0] + t.Cqd[0] + t.G[0] + inp.dtau[0] + st.K_p[0] * e[0] + st.K_d[0] * ev[0]
        tau1 = ma[1] + t.Cqd[1] + t.G[1] + inp.dtau[1] + st.K_p[1] * e[1] + st.K_d[1] * ev[1]
        if st.friction:
            lam = st.friction_lambda
            w = (qd_r[0] + lam * e[0], qd_r[1] + lam * e[1])
            fr = friction_along(self.model, inp.qd, w, st.friction_band)
            tau0 += fr[0]
            tau1 += fr[1]
        return (tau0, tau1)

    def deactivate(self) -> None:
        """Nothing to release."""
