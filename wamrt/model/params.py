"""Parameter sets of the planar WAM (WAM joint 2 = q1 shoulder pitch, WAM joint 4 = q2 elbow).

Frames: each link has a rotating frame (u, v) with v along the link (up at q = 0) and u toward +x at q = 0.
World frame: x forward, z up, gravity along -z; the arm moves in the x-z plane.

Three sets are used:
- ``TRUE_PARAMS``: libbarrett's "inertial specifications Sept 2008" (links 2+3 rigid together), the WAM's
  measured friction scale; what the emulator (the plant) is built from.
- ``DATASHEET_PARAMS``: Barrett's older btclient values combined the same way (up to ~16 % heavier upper
  arm); the deliberately wrong nominal model the controller starts from.
- identified sets, produced by ``wamrt identify`` (``PlanarWamParams.from_dict``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from wamrt.model.linalg2 import Vec2


@dataclass(frozen=True, slots=True)
class PlanarWamParams:
    """Inertial, geometric and friction parameters of the planar 2-link WAM.

    Lengths in m, masses in kg, inertias about the link's own COM in kg m^2 (axis normal to the plane),
    viscous friction in N m s/rad, Coulomb friction in N m, gravity in m/s^2.
    """

    name: str
    m1: float
    c1u: float
    c1v: float
    I1: float
    m2: float
    c2u: float
    c2v: float
    I2: float
    a1u: float = 0.045
    """Shoulder -> elbow axis, in the upper-arm frame (u)."""
    a1v: float = 0.55
    a2u: float = -0.045
    """Elbow axis -> tool point, in the forearm frame (u); 0.35 m blank outer link."""
    a2v: float = 0.35
    fv1: float = 2.52
    fv2: float = 0.37
    fc1: float = 0.63
    fc2: float = 0.94
    fs1: float = 0.0
    """Static friction (the Stribeck curve's peak at qd = 0), N m; the Stribeck term is active when
    fs > fc and vs > 0: bound F_c + (F_s - F_c) exp(-(qd/v_s)^2). 0 (default): Coulomb + viscous only."""
    fs2: float = 0.0
    vs1: float = 0.0
    """Stribeck velocity, rad/s (0: no Stribeck term)."""
    vs2: float = 0.0
    rotor1: float = 0.0
    """Reflected rotor inertia added to M11 (kg m^2); not modelled by default."""
    rotor2: float = 0.0
    gravity: float = 9.81

    @property
    def fv(self) -> Vec2:
        return (self.fv1, self.fv2)

    @property
    def fc(self) -> Vec2:
        return (self.fc1, self.fc2)

    @property
    def stribeck(self) -> tuple[Vec2, Vec2]:
        """(excess F_s - F_c per joint, N m, and v_s per joint, rad/s); excess 0 where the term is off."""
        e1 = self.fs1 - self.fc1 if (self.fs1 > self.fc1 and self.vs1 > 0.0) else 0.0
        e2 = self.fs2 - self.fc2 if (self.fs2 > self.fc2 and self.vs2 > 0.0) else 0.0
        return (e1, e2), (self.vs1 if e1 > 0.0 else 1.0, self.vs2 if e2 > 0.0 else 1.0)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> PlanarWamParams:
        """Build from a mapping; unknown keys are an error naming the key."""
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise KeyError(f"unknown parameter {key!r}")
        return cls(**data)

    def with_(self, **changes: Any) -> PlanarWamParams:
        return replace(self, **changes)


TRUE_PARAMS = PlanarWamParams(
    name="true",
    m1=5.6772,
    c1u=0.00052,
    c1v=0.11925,
    I1=0.20474,
    m2=1.0651,
    c2u=-0.03405,
    c2v=0.14054,
    I2=0.018917,
)
"""The plant: libbarrett Sept-2008 inertias; WAM friction (J2 0.63 N m / 2.52 N m s, J4 0.94 / 0.37)."""

DATASHEET_PARAMS = PlanarWamParams(
    name="datasheet",
    m1=6.5738,
    c1u=0.001474,
    c1v=0.097013,
    I1=0.206892,
    m2=1.0912,
    c2u=-0.033247,
    c2v=0.135914,
    I2=0.019341,
    fv1=1.5,
    fv2=0.25,
    fc1=0.45,
    fc2=0.6,
)
"""The nominal model: btclient's older link values (links 2+3 combined as for the true set) and a
rough friction guess, so identification and the compensator have something real to fix."""

PARAMETER_SETS: dict[str, PlanarWamParams] = {"true": TRUE_PARAMS, "datasheet": DATASHEET_PARAMS}
