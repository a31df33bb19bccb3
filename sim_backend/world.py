"""The PyBullet world: the planar WAM in torque mode, true joint friction and a compliant surface.

World frame: x forward, z up, gravity -z; the arm moves in the x-z plane. The "human body" is a static box
whose face is the plane x = ``surface.x`` (solid for larger x), made compliant with PyBullet's contact
stiffness and damping. Because the tool's collision shape is a sphere of radius ``TOOL_RADIUS`` centred on
the tool point, the box face is placed ``TOOL_RADIUS`` further out: contact starts when the tool point
reaches ``surface.x``, and force / penetration of the tool point is the configured stiffness.

True joint friction (what the nominal model cannot represent exactly): Coulomb with a Stribeck peak,
enforced by PyBullet's velocity motor (an implicit, stiction-capable constraint whose force bound is
F_c + (F_s - F_c) exp(-(qd / v_s)^2)), plus viscous friction applied as a joint torque.

This is the plant: the controller never reads it; ground truth leaves through ``truth()`` only.
"""

from __future__ import annotations

import contextlib
import math
import random
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import pybullet as pb
from pybullet_utils.bullet_client import BulletClient

from sim_backend.drive_train import (
    DriveState,
    DriveTrain,
    applied_torque,
    cable_torque,
    motor_step,
    ripple_torque,
)
from sim_backend.plant_errors import NO_ERRORS, PlantErrors, apply_errors
from sim_backend.urdf import TOOL_RADIUS, URDF_PATH, render_urdf
from wamrt.model.kinematics import elbow_position, forward_kinematics, jacobian
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import TRUE_PARAMS, PlanarWamParams

Vec4 = tuple[float, float, float, float]

TOOL_CONTACT_STIFFNESS = 1e6
"""Tool contact stiffness, N/m. PyBullet combines the two bodies' values in series; much larger values
break its contact solver (measured: 1e8 gave 150 kN/m for a 2 kN/m surface), so the surface's value is
corrected for the series combination instead."""
TOOL_CONTACT_DAMPING = 0.0
"""Tool contact damping, N s/m. PyBullet adds the two bodies' damping values, so the tool adds none."""


def series_partner(target: float, other: float) -> float:
    """The value that, combined in series with ``other``, gives ``target``."""
    return target * other / (other - target)


@dataclass(frozen=True, slots=True)
class SurfaceConfig:
    """The compliant surface. x in m, stiffness N/m, damping N s/m, friction coefficient (Coulomb)."""

    x: float = 0.08
    stiffness: float = 2000.0
    damping: float = 20.0
    friction: float = 0.2
    enabled: bool = True

    def validate(self) -> None:
        for name in ("x", "stiffness", "damping", "friction"):
            v = getattr(self, name)
            if not math.isfinite(v):
                raise ValueError(f"surface.{name} must be finite, got {v!r}")
        if self.stiffness <= 0.0:
            raise ValueError(f"surface.stiffness must be > 0 N/m, got {self.stiffness}")
        if self.damping < 0.0 or self.friction < 0.0:
            raise ValueError("surface.damping and surface.friction must be >= 0")


@dataclass(frozen=True, slots=True)
class JointFriction:
    """True friction per planar joint (q1 = WAM J2, q2 = WAM J4).

    coulomb N m, static (Stribeck peak) N m, stribeck_velocity rad/s, viscous N m s/rad.
    """

    coulomb: Vec2 = (0.63, 0.94)
    static: Vec2 = (0.95, 1.35)
    stribeck_velocity: Vec2 = (0.05, 0.05)
    viscous: Vec2 = (2.52, 0.37)

    def torque(self, qd: Vec2) -> Vec2:
        """The friction torque the joints feel while sliding at qd (rad/s), N m (opposes motion)."""
        return (self._one(0, qd[0]), self._one(1, qd[1]))

    def bound(self, i: int, v: float) -> float:
        c, s, vs = self.coulomb[i], self.static[i], self.stribeck_velocity[i]
        return c + (s - c) * math.exp(-((v / vs) ** 2))

    def _one(self, i: int, v: float) -> float:
        if v == 0.0:
            return 0.0
        return math.copysign(self.bound(i, v), v) + self.viscous[i] * v

    def scaled(self, k: float) -> JointFriction:
        """Coulomb, static and viscous friction times ``k`` (the Stribeck velocity kept)."""
        if k == 1.0:
            return self
        return JointFriction(
            coulomb=(self.coulomb[0] * k, self.coulomb[1] * k),
            static=(self.static[0] * k, self.static[1] * k),
            stribeck_velocity=self.stribeck_velocity,
            viscous=(self.viscous[0] * k, self.viscous[1] * k),
        )


NO_FRICTION = JointFriction(coulomb=(0.0, 0.0), static=(0.0, 0.0), viscous=(0.0, 0.0))


@dataclass(frozen=True, slots=True)
class WorldConfig:
    """Emulator settings. physics_hz is the PyBullet step rate (Hz)."""

    params: PlanarWamParams = TRUE_PARAMS
    physics_hz: float = 1000.0
    surface: SurfaceConfig = field(default_factory=SurfaceConfig)
    friction: JointFriction = field(default_factory=JointFriction)
    torque_noise: float = 0.0
    """Std of white actuator torque noise, N m."""
    seed: int = 0
    q1_lower: float = -2.2
    """Widened J2 stop (rad): the paper's start pose needs q1 = -2.09, past the real -2.0 stop."""
    errors: PlantErrors = NO_ERRORS
    """Model errors applied to ``params`` and ``friction`` (link masses and inertias, joint friction, a
    tool payload): the plant the world simulates is ``plant_params`` with ``plant_friction``."""
    drive: DriveTrain = field(default_factory=DriveTrain)
    """The drive train between pucks and links (``sim_backend.drive_train``): the WAM's cable drive, torque
    constants, ripple and load-dependent friction; ``RIGID_DRIVE`` is the ideal one."""

    @property
    def plant_params(self) -> PlanarWamParams:
        """The inertial parameters the world simulates (``params`` with ``errors`` applied)."""
        return apply_errors(self.params, self.errors)

    @property
    def plant_friction(self) -> JointFriction:
        """The joint friction the world applies (``friction`` times ``errors.friction_scale``)."""
        return self.friction.scaled(self.errors.friction_scale)


class Truth(NamedTuple):
    """Ground truth at one instant (never given to the controller)."""

    t: float
    """Emulator time, s."""
    q: Vec2
    qd: Vec2
    x: Vec2
    """Tool point, m."""
    xd: Vec2
    f_contact: Vec2
    """Force the surface exerts on the tool, world (x, z), N."""
    tau_applied: Vec2
    """Actuator torque applied to the planar joints, N m (after any noise)."""
    penetration: float
    """Tool point depth past the surface face, m (0 when not in contact)."""


def _quiet_client() -> BulletClient:
    """A DIRECT client, without the banner PyBullet's C code prints on stdout (it would corrupt JSON
    output of the benchmarks)."""
    import os
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            return BulletClient(connection_mode=pb.DIRECT)
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class ArmWorld:
    """A PyBullet DIRECT world holding one planar WAM and the surface.

    Torques are held between calls to ``set_joint_torques``; ``step(dt)`` advances by whole physics steps.

    In real time the wall clock runs between physics steps: :attr:`lead` (s, >= 0; below ``dt`` unless the
    emulator's tick is late) is how far the present instant is past the last completed step. A reading then
    gives the joints at the present instant (extrapolated by their rates), and a torque that arrives
    part-way through a step acts for the rest of that step only (the step applies the time-weighted torque),
    as a puck samples its encoder and drives its motor when a frame arrives rather than on a physics step's
    boundary. The real-time emulator sets ``lead`` at each frame and steps physics only on its tick, after
    the reply: a physics step between a request and its reply would delay every reply by a step's compute.
    Lock-step runs keep ``lead`` at 0, where both are exact.
    """

    def __init__(self, config: WorldConfig | None = None) -> None:
        self.config = cfg = config or WorldConfig()
        cfg.surface.validate()
        cfg.errors.validate()
        cfg.drive.validate()
        self.drive = cfg.drive
        self._cable = cfg.drive.cable
        self._motor = DriveState()
        """The motor side (joint-equivalent): what the motor encoders measure."""
        self._tau_cable: Vec2 = (0.0, 0.0)
        self.friction = cfg.plant_friction
        """The joint friction applied (the configured one with the model errors' scale)."""
        plant = cfg.plant_params
        if not (cfg.physics_hz >= 500.0 and math.isfinite(cfg.physics_hz)):
            raise ValueError(f"physics_hz must be >= 500 Hz, got {cfg.physics_hz}")
        self.model = PlanarWamModel.from_params(cfg.params)
        """The configured parameter set's model, for ground-truth kinematics only (geometry, which the
        model errors do not change)."""
        self.dt = 1.0 / cfg.physics_hz
        self._rng = random.Random(cfg.seed)
        self._c = _quiet_client()
        c = self._c
        c.setGravity(0.0, 0.0, -cfg.params.gravity)
        c.setTimeStep(self.dt)
        c.setPhysicsEngineParameter(deterministicOverlappingPairs=1, numSolverIterations=50)
        if plant == TRUE_PARAMS and cfg.q1_lower == -2.2:
            self.arm = c.loadURDF(str(URDF_PATH), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE)
        else:
            with tempfile.TemporaryDirectory() as tmp:
                path = Path(tmp) / "planar_wam.urdf"
                path.write_text(render_urdf(plant, q1_lower=cfg.q1_lower))
                self.arm = c.loadURDF(str(path), useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE)
        self.joints = (0, 1)
        self.tool_link = 1
        for link in (-1, 0, 1):
            c.changeDynamics(self.arm, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0)
        # A very stiff, high-friction tool so that the surface's values set the contact (PyBullet combines
        # stiffness in series and multiplies friction coefficients).
        c.changeDynamics(
            self.arm,
            self.tool_link,
            contactStiffness=TOOL_CONTACT_STIFFNESS,
            contactDamping=TOOL_CONTACT_DAMPING,
            lateralFriction=1.0,
            spinningFriction=0.0,
            rollingFriction=0.0,
        )
        c.setCollisionFilterPair(self.arm, self.arm, 0, 1, 0)
        self.surface_body: int | None = None
        if cfg.surface.enabled:
            self._make_surface(cfg.surface)
        self._tau: Vec2 = (0.0, 0.0)
        self._tau_step: Vec2 = (0.0, 0.0)
        """The torque the step in progress applies: the time-weighted mean of what arrived during it."""
        self._tau_applied: Vec2 = (0.0, 0.0)
        self.lead = 0.0
        """Wall time past the last completed step, s (set by the real-time emulator; 0 lock-step)."""
        self._t = 0.0
        self._steps = 0
        self._braked = False
        self._q: Vec2 = (0.0, 0.0)
        self._qd: Vec2 = (0.0, 0.0)
        self.reset((0.0, 0.0))

    # -- set-up -----------------------------------------------------------------------------------------
    def _make_surface(self, s: SurfaceConfig) -> None:
        c = self._c
        half = (0.25, 0.2, 1.0)
        shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
        visual = c.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=(0.9, 0.6, 0.55, 0.6))
        face = s.x + TOOL_RADIUS
        self.surface_body = c.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=(face + half[0], 0.0, 0.5),
        )
        c.changeDynamics(
            self.surface_body,
            -1,
            contactStiffness=series_partner(s.stiffness, TOOL_CONTACT_STIFFNESS),
            contactDamping=s.damping,
            lateralFriction=s.friction,
            spinningFriction=0.0,
            rollingFriction=0.0,
        )

    def reset(self, q: Vec2, qd: Vec2 = (0.0, 0.0)) -> None:
        """Place the arm at q (rad) with rates qd (rad/s); time is not reset."""
        for i, j in enumerate(self.joints):
            self._c.resetJointState(self.arm, j, q[i], qd[i])
        self._read_state()
        self._motor.theta, self._motor.omega = self._q, self._qd
        self._tau_cable = (0.0, 0.0)

    # -- stepping -----------------------------------------------------------------------------------------
    def set_torque(self, tau: Vec2, delay: float = 0.0) -> None:
        """Commanded actuator torques on the planar joints (N m), held until the next call; from
        :attr:`lead` into the step in progress (``delay`` s later still: a frame's time on the bus). The
        motors produce them through their torque-constant errors. A torque due past the step in progress
        acts from the next step's start."""
        new = applied_torque(self.drive, (float(tau[0]), float(tau[1])))
        rest = 1.0 - min(max((self.lead + delay) / self.dt, 0.0), 1.0)
        old, step = self._tau, self._tau_step
        self._tau_step = (step[0] + (new[0] - old[0]) * rest, step[1] + (new[1] - old[1]) * rest)
        self._tau = new

    def set_joint_torques(self, tau: Vec4, delay: float = 0.0) -> None:
        """WAM J1..J4 torques (N m), ``delay`` s after the present instant; J1 and J3 are held by the
        fixture, so only J2 and J4 act."""
        self.set_torque((tau[1], tau[3]), delay)

    def step(self, duration: float) -> None:
        """Advance by ``round(duration / dt)`` physics steps (at least one)."""
        n = max(1, round(duration / self.dt))
        for _ in range(n):
            self._substep()

    def hold_for(self, duration: float) -> None:
        """Advance the clock by whole physics steps with the arm held still (no physics): bring-up with the
        arm resting at its home pose, as a real WAM rests on its stops before it is zeroed."""
        self._steps += max(1, round(duration / self.dt))
        self._t = self._steps * self.dt
        self._tau_step = self._tau

    def advance(self, steps: int, braked: bool) -> None:
        """``steps`` physics steps; ``braked`` (the motor pucks in MODE 0, not active): the arm is held at
        rest where it is and only the clock advances, as the emulated motors brake."""
        if braked:
            if not self._braked:
                theta = self._motor.theta
                self.reset(self._q)
                self._motor.theta = (
                    theta  # the brakes hold the motors where they are: the cable keeps its stretch
                )
                self._braked = True
            self.hold_for(steps * self.dt)
            return
        self._braked = False
        for _ in range(steps):
            self._substep()

    def substep(self) -> None:
        """One physics step of ``dt`` s with the torque held (no brake)."""
        self._substep()

    def _substep(self) -> None:
        c = self._c
        cfg = self.config
        fr = self.friction
        drive = self.drive
        qd = self._qd
        tau = self._tau_step
        self._tau_step = self._tau
        self.lead = 0.0
        if cfg.torque_noise > 0.0:
            g = self._rng.gauss
            tau = (tau[0] + g(0.0, cfg.torque_noise), tau[1] + g(0.0, cfg.torque_noise))
        self._tau_applied = tau
        if self._cable:
            m = self._motor
            rip = ripple_torque(drive, m.theta)
            link = self._tau_cable = cable_torque(drive, m, self._q, qd)
            motor_step(drive, m, (tau[0] + rip[0], tau[1] + rip[1]), link, self.dt)
        else:
            rip = ripple_torque(drive, self._q)
            link = self._tau_cable = (tau[0] + rip[0], tau[1] + rip[1])
        mu = drive.load_friction
        c.setJointMotorControlArray(
            self.arm,
            self.joints,
            pb.VELOCITY_CONTROL,
            targetVelocities=(0.0, 0.0),
            forces=(fr.bound(0, qd[0]) + mu * abs(link[0]), fr.bound(1, qd[1]) + mu * abs(link[1])),
        )
        c.setJointMotorControlArray(
            self.arm,
            self.joints,
            pb.TORQUE_CONTROL,
            forces=(link[0] - fr.viscous[0] * qd[0], link[1] - fr.viscous[1] * qd[1]),
        )
        c.stepSimulation()
        self._steps += 1
        self._t = self._steps * self.dt
        self._read_state()
        if not self._cable:
            self._motor.theta, self._motor.omega = self._q, self._qd

    def _read_state(self) -> None:
        s = self._c.getJointStates(self.arm, self.joints)
        self._q = (s[0][0], s[1][0])
        self._qd = (s[0][1], s[1][1])

    # -- readings -----------------------------------------------------------------------------------------
    def time(self) -> float:
        """Emulator time, s."""
        return self._t

    @property
    def q(self) -> Vec2:
        return self._q

    @property
    def qd(self) -> Vec2:
        return self._qd

    @property
    def q_motor(self) -> Vec2:
        """The motor side's joint-equivalent angles (rad): what the motor encoders measure (``q`` with a
        rigid drive)."""
        return self._motor.theta

    @property
    def tau_cable(self) -> Vec2:
        """The torque the drive transmitted to the links in the last step, N m (ripple included)."""
        return self._tau_cable

    def q_now(self) -> Vec2:
        """Link angles (rad) at the present instant: the last step's, moved on by :attr:`lead`."""
        q, qd, h = self._q, self._qd, self.lead
        return (q[0] + qd[0] * h, q[1] + qd[1] * h)

    def motor_q_now(self, ahead: float = 0.0) -> Vec2:
        """The motor side's joint-equivalent angles (rad) ``ahead`` s past the present instant
        (:attr:`q_motor` moved on by :attr:`lead` + ``ahead``)."""
        m = self._motor
        q, qd, h = m.theta, m.omega, self.lead + ahead
        return (q[0] + qd[0] * h, q[1] + qd[1] * h)

    def joint_positions(self, ahead: float = 0.0) -> Vec4:
        """WAM J1..J4 angles (rad) as the motor encoders measure them (the motor side of the cable drive),
        ``ahead`` s past the present instant (an encoder latched a frame's time later); J1 = J3 = 0."""
        q = self.motor_q_now(ahead)
        return (0.0, q[0], 0.0, q[1])

    def link_positions(self) -> Vec4:
        """WAM J1..J4 link angles (rad) at the present instant, as joint encoders measure them."""
        q = self.q_now()
        return (0.0, q[0], 0.0, q[1])

    def joint_velocities(self) -> Vec4:
        return (0.0, self._qd[0], 0.0, self._qd[1])

    def elbow_and_tool_speed(self) -> tuple[float, float]:
        """Cartesian speeds (m/s) of the elbow axis and the tool point, for the safety puck."""
        q, qd = self._q, self._qd
        j = jacobian(self.model, q)
        vx = j[0] * qd[0] + j[1] * qd[1]
        vz = j[2] * qd[0] + j[3] * qd[1]
        return self.model.l1 * abs(qd[0]), math.hypot(vx, vz)

    def contact_force(self) -> Vec2:
        """Force the surface exerts on the tool (world x, z), N, from PyBullet's contact points."""
        if self.surface_body is None:
            return (0.0, 0.0)
        fx = fz = 0.0
        for cp in self._c.getContactPoints(self.arm, self.surface_body):
            n = cp[7]  # contact normal on B (surface), pointing toward A (arm)
            fn = cp[9]
            f1, d1 = cp[10], cp[11]
            f2, d2 = cp[12], cp[13]
            fx += fn * n[0] + f1 * d1[0] + f2 * d2[0]
            fz += fn * n[2] + f1 * d1[2] + f2 * d2[2]
        return (fx, fz)

    def truth(self) -> Truth:
        """The state at the present instant (``lead`` past the last step; rates and force of that step)."""
        q, qd = self.q_now(), self._qd
        x = forward_kinematics(self.model, q)
        j = jacobian(self.model, q)
        xd = (j[0] * qd[0] + j[1] * qd[1], j[2] * qd[0] + j[3] * qd[1])
        pen = max(0.0, x[0] - self.config.surface.x) if self.surface_body is not None else 0.0
        return Truth(self._t + self.lead, q, qd, x, xd, self.contact_force(), self._tau_applied, pen)

    def elbow(self) -> Vec2:
        return elbow_position(self.model, self._q)

    def close(self) -> None:
        with contextlib.suppress(pb.error):
            self._c.disconnect()

    def __enter__(self) -> ArmWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
