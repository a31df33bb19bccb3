"""The emulated WAM's drive train, between the pucks and the links: what a real WAM has and the controllers'
rigid-body model lacks.

Per planar joint (q1 = WAM J2, q2 = WAM J4), in joint-equivalent units (motor angles and torques mapped
through the transmission, rad and N m at the joint):

- **motor torque**: the pucks' commanded motor torques times ``1 + kt_error`` per motor (a puck's torque
  constant is a calibrated value, not the nominal IPNM);
- **cable drive** (``cable``): each joint's motors are a rotor of reflected inertia ``rotor_inertia``
  (kg m^2) joined to the link by a cable of stiffness ``cable_stiffness`` (N m/rad) and damping
  ``cable_damping`` (N m s/rad). The motor encoders, and so the pucks' position replies, measure the motor
  side; the links move on the far side of the cable. Without it the drive is rigid and rotorless;
- **torque ripple** (``cogging_nm``): a sinusoid of ``COGGING_HARMONIC`` cycles per motor revolution on
  each motor (N m at the motor), phases ``COGGING_PHASE``;
- **load-dependent friction** (``load_friction``): the joint's dry-friction bound grows by this fraction of
  the torque the cable transmits (cable tension loads the pulleys' bearings), so friction depends on the
  pose through gravity and on the contact force.

The state this module integrates (:class:`DriveState`) is the motor side; :class:`sim_backend.world.ArmWorld`
owns the links (PyBullet) and calls :func:`motor_step` once per physics step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from wamrt.model.linalg2 import Vec2
from wamrt.protocol import units

Vec4 = tuple[float, float, float, float]

COGGING_HARMONIC = 6
"""Torque-ripple cycles per motor revolution: 12 poles, 6 electrical cycles (the WAM's motors)."""
COGGING_PHASE: Vec4 = (0.0, 1.1, 2.3, 0.7)
"""Ripple phase per motor, rad (the encoder's zero is arbitrary relative to the magnets)."""


@dataclass(frozen=True, slots=True)
class DriveTrain:
    """The drive-train settings (``[emulator]``); :data:`RIGID_DRIVE` changes nothing."""

    cable: bool = True
    rotor_inertia: Vec2 = (0.189, 0.035)
    """Reflected rotor inertia at each joint, kg m^2 (J2: motors 2 + 3 through the differential)."""
    cable_stiffness: Vec2 = (6700.0, 2200.0)
    """N m/rad at the joint: the locked-link motor resonance sqrt(k / J_rotor) at 30 and 40 Hz."""
    cable_damping: Vec2 = (7.1, 1.8)
    """N m s/rad at the joint: a damping ratio of 0.1 on that resonance."""
    kt_error: Vec4 = (0.02, -0.05, -0.01, -0.039)
    """Relative torque-constant error per motor 1..4 (applied = commanded x (1 + error))."""
    cogging_nm: float = 0.008
    """Ripple amplitude per motor, N m at the motor."""
    load_friction: float = 0.04
    """Dry-friction bound added per N m the cable transmits (dimensionless)."""

    def validate(self) -> None:
        """ValueError naming the field when a value is not finite or out of range."""
        for name in ("rotor_inertia", "cable_stiffness", "cable_damping", "kt_error"):
            for v in getattr(self, name):
                if not math.isfinite(v):
                    raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")
        if self.cable:
            for name in ("rotor_inertia", "cable_stiffness"):
                if min(getattr(self, name)) <= 0.0:
                    raise ValueError(
                        f"{name} must be > 0 with the cable drive on, got {getattr(self, name)!r}"
                    )
        if min(self.cable_damping) < 0.0:
            raise ValueError(f"cable_damping must be >= 0, got {self.cable_damping!r}")
        if min(self.kt_error) <= -1.0:
            raise ValueError(f"kt_error must be > -1 (a torque constant > 0), got {self.kt_error!r}")
        for name in ("cogging_nm", "load_friction"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")

    @property
    def rigid(self) -> bool:
        """True when the drive changes nothing (no cable, exact torque constants, no ripple)."""
        return self == RIGID_DRIVE


RIGID_DRIVE = DriveTrain(cable=False, kt_error=(0.0, 0.0, 0.0, 0.0), cogging_nm=0.0, load_friction=0.0)
"""The ideal drive: rigid, rotorless, exact torque constants, no ripple, load-independent friction."""


def applied_torque(drive: DriveTrain, tau: Vec2) -> Vec2:
    """The planar joint torques (N m) the motors produce for commanded joint torques ``tau`` (J1 = J3 = 0
    commanded: the fixture's joints), through each motor's torque-constant error."""
    e = drive.kt_error
    if e == (0.0, 0.0, 0.0, 0.0):
        return tau
    m = units.joint_torque_to_motor((0.0, tau[0], 0.0, tau[1]))
    j = units.motor_torque_to_joint(
        (m[0] * (1 + e[0]), m[1] * (1 + e[1]), m[2] * (1 + e[2]), m[3] * (1 + e[3]))
    )
    return (j[1], j[3])


def ripple_torque(drive: DriveTrain, theta: Vec2) -> Vec2:
    """The motors' torque ripple at joint-equivalent motor angles ``theta`` (rad), as planar joint torques
    (N m)."""
    a = drive.cogging_nm
    if a == 0.0:
        return (0.0, 0.0)
    m = units.joint_to_motor((0.0, theta[0], 0.0, theta[1]))
    n, ph = COGGING_HARMONIC, COGGING_PHASE
    r = (
        0.0,
        a * math.sin(n * m[1] + ph[1]),
        a * math.sin(n * m[2] + ph[2]),
        a * math.sin(n * m[3] + ph[3]),
    )
    j = units.motor_torque_to_joint(r)
    return (j[1], j[3])


@dataclass(slots=True)
class DriveState:
    """The motor side of each joint: joint-equivalent angle theta (rad) and rate omega (rad/s)."""

    theta: Vec2 = (0.0, 0.0)
    omega: Vec2 = (0.0, 0.0)


def cable_torque(drive: DriveTrain, s: DriveState, q: Vec2, qd: Vec2) -> Vec2:
    """The torque the cable transmits to each link (N m): k (theta - q) + c (omega - qd)."""
    k, c = drive.cable_stiffness, drive.cable_damping
    return (
        k[0] * (s.theta[0] - q[0]) + c[0] * (s.omega[0] - qd[0]),
        k[1] * (s.theta[1] - q[1]) + c[1] * (s.omega[1] - qd[1]),
    )


def motor_step(drive: DriveTrain, s: DriveState, tau_motor: Vec2, tau_cable: Vec2, dt: float) -> None:
    """Advance the rotors by ``dt`` s (semi-implicit Euler) under the motor torque (ripple included) and the
    cable's reaction."""
    j = drive.rotor_inertia
    w = (
        s.omega[0] + dt * (tau_motor[0] - tau_cable[0]) / j[0],
        s.omega[1] + dt * (tau_motor[1] - tau_cable[1]) / j[1],
    )
    s.omega = w
    s.theta = (s.theta[0] + dt * w[0], s.theta[1] + dt * w[1])
