"""Cartesian inverse-dynamics position control (paper Sec. 5.2, Eqs. 41-42), the control group.

Imposes X_dd - X_dd_d + K_D (X_d - X_d_d) + K_p (X - X_d) = 0 (world x-z; K_p 1/s^2, K_D 1/s) with the
estimated external force cancelled as a disturbance:

    a   = X_dd_d - K_D (X_d_hat - X_d_d) - K_p (X - X_d)                  (m/s^2)
    tau = M J^-1 (a - J_d q_d) + C q_d + F + G - J^T F_ext_hat + dtau     (N m)

Against the surface the arm behaves as infinitely stiff and presses toward the reference inside the body, so
the contact force grows to the surface stiffness times the reference's depth, or, on a stiffer surface, until
the joint torque limit holds it (the paper's Fig. 14 reports the force growing, "the system appears
unstable"; here it plateaus: 38 N with 19 mm of penetration on the paper's 2000 N/m surface, about 53 N at
50-200 kN/m with J2's torque at its 25 N m limit in 80 % of the cycles, at 500 Hz as at 100 Hz).
"""

from __future__ import annotations

from wamrt.control.base import ControlInput
from wamrt.control.id_impedance import joint_space_law
from wamrt.control.settings import PositionSettings
from wamrt.model import linalg2 as la
from wamrt.model.linalg2 import Vec2


class PositionController:
    """Cartesian inverse-dynamics tracking of the reference."""

    name = "position"
    s: Vec2 = (0.0, 0.0)
    """No sliding variable (``Controller.s``)."""

    def __init__(self, settings: PositionSettings | None = None) -> None:
        self.settings = settings or PositionSettings()
        self._damping = 0.0
        self._e: Vec2 = (0.0, 0.0)

    def activate(self, inp: ControlInput, tau_prev: Vec2) -> None:
        """Stateless: nothing to seed."""

    def update(self, inp: ControlInput) -> Vec2:
        st = self.settings
        t = inp.terms
        e = la.sub(t.x, inp.ref.x)
        ev = la.sub(la.matvec(t.J, inp.qd), inp.ref.xd)
        xdd = inp.ref.xdd
        a = (
            xdd[0] - st.K_D[0] * ev[0] - st.K_p[0] * e[0],
            xdd[1] - st.K_D[1] * ev[1] - st.K_p[1] * e[1],
        )
        if not st.cancel_force:
            inp = inp.with_f_ext((0.0, 0.0))
        tau, self._damping = joint_space_law(inp, a, st.friction)
        self._e = e
        return tau

    def deactivate(self) -> None:
        """Stateless."""

    @property
    def position_error(self) -> Vec2:
        """Joint position error q_d - q of the last update, rad."""
        return self._e
