"""Model errors of the emulated arm: the plant made heavier, lighter, stickier or loaded, by settings that
only the emulator reads (``[emulator] mass_scale``, ``inertia_scale``, ``friction_scale``, ``payload_kg``).

The controllers and observers never see these: they keep their nominal model, so every setting here is a
model error they do not know about (the robustness map, ``wamrt experiment --robustness``).

- ``mass_scale`` multiplies both link masses with the centres of mass kept, so gravity torque and every
  first moment scale by it;
- ``inertia_scale`` multiplies both links' inertias about their own centres of mass (kg m^2);
- ``friction_scale`` multiplies the joints' Coulomb, static (Stribeck peak) and viscous friction (the
  Stribeck velocity is kept);
- ``upper_arm_moment_scale`` multiplies the upper arm's first moment (its centre of mass moved along its
  own radius, mass kept); ``forearm_moment_scale`` and ``forearm_moment_rotation_deg`` scale the forearm's
  and turn it in the forearm frame (positive from v toward u): a real arm's gravity differs from its
  datasheet's by its own tolerances, cabling and tools (libbarrett's shipped 4-DOF gravity calibration
  against its nominal masses: forearm +16 % and 8 degrees, upper arm -1 %);
- ``payload_kg`` is a point mass rigidly fixed at the tool point, lumped into the forearm's inertial: its
  mass added, the centre of mass moved toward the tool, the parallel-axis inertias of both parts about the
  new centre summed. Forearm frame (u, v) as in ``wamrt.model.params``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from wamrt.model.params import PlanarWamParams


@dataclass(frozen=True, slots=True)
class PlantErrors:
    """Scales (dimensionless) and a tool payload (kg) applied to the emulated arm; the defaults change
    nothing."""

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    friction_scale: float = 1.0
    payload_kg: float = 0.0
    upper_arm_moment_scale: float = 1.0
    forearm_moment_scale: float = 1.0
    forearm_moment_rotation_deg: float = 0.0

    def validate(self) -> None:
        """ValueError naming the field when a value is not finite, a scale is not positive (friction may
        be 0: a frictionless plant) or the payload is negative."""
        for name in (
            "mass_scale",
            "inertia_scale",
            "friction_scale",
            "payload_kg",
            "upper_arm_moment_scale",
            "forearm_moment_scale",
            "forearm_moment_rotation_deg",
        ):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        for name in ("mass_scale", "inertia_scale", "upper_arm_moment_scale", "forearm_moment_scale"):
            if getattr(self, name) <= 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if self.friction_scale < 0.0:
            raise ValueError(f"friction_scale must be >= 0, got {self.friction_scale!r}")
        if self.payload_kg < 0.0:
            raise ValueError(f"payload_kg must be >= 0 kg, got {self.payload_kg!r}")

    @property
    def nominal(self) -> bool:
        """True when the errors change nothing."""
        return self == PlantErrors()


NO_ERRORS = PlantErrors()


def with_payload(p: PlanarWamParams, mass: float) -> PlanarWamParams:
    """``p`` with a point mass ``mass`` (kg) rigidly at the tool point (a2u, a2v of the forearm frame)
    lumped into the forearm: m2 + mass, the combined centre of mass, I2 about it (parallel axes)."""
    if mass == 0.0:
        return p
    m = p.m2 + mass
    cu = (p.m2 * p.c2u + mass * p.a2u) / m
    cv = (p.m2 * p.c2v + mass * p.a2v) / m
    inertia = (
        p.I2 + p.m2 * ((p.c2u - cu) ** 2 + (p.c2v - cv) ** 2) + mass * ((p.a2u - cu) ** 2 + (p.a2v - cv) ** 2)
    )
    return replace(p, m2=m, c2u=cu, c2v=cv, I2=inertia)


def apply_errors(p: PlanarWamParams, e: PlantErrors) -> PlanarWamParams:
    """The inertial parameters of the emulated arm: ``p``'s masses and inertias scaled, then the payload
    added. Geometry and ``p``'s friction fields are kept (the world's joint friction is separate)."""
    if e.nominal:
        return p
    a = math.radians(e.forearm_moment_rotation_deg)
    s1, s2 = e.upper_arm_moment_scale, e.forearm_moment_scale
    scaled = replace(
        p,
        name=f"{p.name}+errors",
        m1=p.m1 * e.mass_scale,
        m2=p.m2 * e.mass_scale,
        I1=p.I1 * e.inertia_scale,
        I2=p.I2 * e.inertia_scale,
        c1u=p.c1u * s1,
        c1v=p.c1v * s1,
        c2u=s2 * (p.c2u * math.cos(a) + p.c2v * math.sin(a)),
        c2v=s2 * (p.c2v * math.cos(a) - p.c2u * math.sin(a)),
    )
    return with_payload(scaled, e.payload_kg)
