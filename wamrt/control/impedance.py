"""The target impedance M_d (Xdd - Xdd_d) + B_d (Xd - Xd_d) + K_d (X - X_d) = F_ext (Eq. 21, F_ext the force
the environment exerts on the tool) and its accuracy measure I_e (Eq. 23).

M_d kg, B_d N s/m, K_d N/m, each a 2x2 row-major matrix over world (x, z) (diagonal by default).
"""

from __future__ import annotations

from dataclasses import dataclass

from wamrt.model import linalg2 as la
from wamrt.model.linalg2 import Mat2, Vec2


@dataclass(frozen=True, slots=True)
class ImpedanceParams:
    """Desired inertia, damping and stiffness (2x2, world x-z)."""

    M_d: Mat2 = (2.0, 0.0, 0.0, 2.0)
    B_d: Mat2 = (40.0, 0.0, 0.0, 40.0)
    K_d: Mat2 = (200.0, 0.0, 0.0, 200.0)

    @property
    def M_d_inv(self) -> Mat2:
        return la.inv(self.M_d)


def impedance_error(
    imp: ImpedanceParams, x: Vec2, xd: Vec2, xdd: Vec2, x_d: Vec2, xd_d: Vec2, xdd_d: Vec2, f_ext: Vec2
) -> Vec2:
    """I_e = M_d (Xdd - Xdd_d) + B_d (Xd - Xd_d) + K_d (X - X_d) - F_ext, N (Eq. 23)."""
    a = la.matvec(imp.M_d, la.sub(xdd, xdd_d))
    b = la.matvec(imp.B_d, la.sub(xd, xd_d))
    k = la.matvec(imp.K_d, la.sub(x, x_d))
    return (a[0] + b[0] + k[0] - f_ext[0], a[1] + b[1] + k[1] - f_ext[1])
