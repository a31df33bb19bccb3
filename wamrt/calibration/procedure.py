"""The calibration procedure, the same live and lock-step: each pose approached in joint position control
from both sides, the holding torque averaged on each side, the two sides averaged, the fit.

Why both sides: a joint that comes to rest is held by its stiction as well as by its motor, so the torque
that holds it differs from gravity by up to its static friction, with the sign of the direction it came
from; approached once from below and once from above (``APPROACH_RAD`` at ``APPROACH_SPEED``, as
libbarrett's gravity calibration does), the two friction offsets cancel in the mean.

Why the torque less the compensator's part: the daemon's model keeps adding the compensator's torque to its
own gravity (``ControllerManager.dtau``), so the gravity it needs is what holds the arm minus that part.
With no compensator this is the commanded torque itself. Either way it is what was commanded, not what
the joint delivered, so a torque-constant error is calibrated away too.

The arm is reached through an :class:`ArmSession`: the live daemon over Zenoh (``wamrt.calibration.live``)
or the daemon's cycle lock-step against the emulated arm (``wamrt.calibration.lockstep``).
"""

from __future__ import annotations

import datetime
import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from typing import Protocol

from wamrt.gravity.calfile import GravityCalibration, PoseRecord
from wamrt.gravity.fit import CalibrationError, fit_first_moments
from wamrt.model.linalg2 import Vec2
from wamrt.rt.reference import JOINT_SPEED

POSES: tuple[Vec2, ...] = (
    (-1.1, 2.5),
    (-1.0, 1.3),
    (-0.7, 1.6),
    (-0.5, 0.3),
    (-0.3, 0.7),
    (-0.3, -0.6),
)
"""The planar poses (rad), in the order visited: q1 over [-1.1, -0.3] and q1 + q2 over [-0.9, 1.4] (both
vectors observable), the tool behind the surface (x <= -0.07 m) and within 0.5 m of the shoulder's
vertical, so that a 2 kg tool is held within the torque limit; the joint-space moves between them stay
behind the surface too. The folded pose nearest the power-on pose comes first, and the upper arm stays
near upright where the forearm reaches out (a 2 kg tool sags the first pass's holds by up to 0.17 rad): a
move straight from the power-on pose to an extended pose swings the tool 0.9 m out behind the shoulder,
where a 2 kg tool the model does not know yet needs more than J2's 25 N m limit and the arm falls."""
APPROACH_RAD: Vec2 = (0.03, 0.1)
"""Each pose is approached from this far below and above, per joint, rad: libbarrett's 0.03 rad on the
shoulder; the elbow is held by the move's softer gain (``[controller.move] K_p``, 60 N m/rad against
libbarrett's 500), so that it needs 2 F_s / K_p = 0.045 rad of lag to reverse out of its stiction, which a
0.03 rad approach never builds up: 0.1 rad."""
APPROACH_SPEED = 0.05
"""... at this peak joint rate, rad/s."""
FAR_FROM_POSE_RAD = 0.2
"""A pose held further than this from its target (rad, either joint) is named when the procedure then fails:
a tool too heavy for the poses holds them far off, a joint at its torque limit (the first pass's holds of a
2 kg tool on the datasheet arm sag by up to 0.17 rad)."""


@dataclass(frozen=True, slots=True)
class ProcedureSettings:
    """Times s, angles rad, rates rad/s."""

    hold_s: float = 4.0
    """The holding torque is averaged over this long on each side (libbarrett: 2000 samples, 4 s)."""
    settle_s: float = 1.0
    """Wait after each approach ends before averaging."""
    approach_rad: Vec2 = APPROACH_RAD
    approach_speed: float = APPROACH_SPEED
    travel_speed: float = JOINT_SPEED
    """Peak joint rate of the moves between poses."""


class ArmSession(Protocol):
    """What the procedure needs of an active arm."""

    def move_to(self, q: Vec2, speed: float) -> float:
        """Start a joint-space move to q (rad) peaking at ``speed`` (rad/s), then hold q; its duration, s."""
        ...

    def wait(self, seconds: float) -> None:
        """Let the arm run for ``seconds``."""

    def average(self, seconds: float) -> tuple[Vec2, Vec2]:
        """Over the next ``seconds``: the mean measured pose (rad) and the mean holding torque, commanded
        less the compensator's part (N m)."""
        ...


def run_procedure(
    session: ArmSession,
    poses: Sequence[Vec2] = POSES,
    settings: ProcedureSettings | None = None,
    *,
    arm: str = "",
    mode: str = "",
    model: str = "",
    progress: Callable[[str], None] = lambda line: None,
) -> GravityCalibration:
    """Hold each pose from both sides, fit, and return the calibration (not yet written)."""
    st = settings or ProcedureSettings()
    measured_q: list[Vec2] = []
    measured_tau: list[Vec2] = []
    sides_of: list[tuple[Vec2, Vec2]] = []
    try:
        _hold_poses(session, poses, st, measured_q, measured_tau, sides_of, progress)
    except CalibrationError as e:
        far = [
            f"pose {k + 1} was held at [{q[0]:+.3f}, {q[1]:+.3f}] rad, [{q[0] - t[0]:+.3f}, "
            f"{q[1] - t[1]:+.3f}] rad from its target, with [{tau[0]:+.2f}, {tau[1]:+.2f}] N m"
            for k, (t, q, tau) in enumerate(zip(poses, measured_q, measured_tau, strict=False))
            if max(abs(q[0] - t[0]), abs(q[1] - t[1])) > FAR_FROM_POSE_RAD
        ]
        if not far:
            raise
        raise CalibrationError(
            f"{e}; before that, "
            + "; ".join(far)
            + " (a tool heavier than the calibration poses allow: a joint at its torque limit holds them "
            "far off)"
        ) from e
    moments, residuals = fit_first_moments(measured_q, measured_tau)
    n = len(residuals)
    rms = (
        math.sqrt(sum(r[0] * r[0] for r in residuals) / n),
        math.sqrt(sum(r[1] * r[1] for r in residuals) / n),
    )
    records = tuple(
        PoseRecord(t, q, tau, s, r)
        for t, q, tau, s, r in zip(poses, measured_q, measured_tau, sides_of, residuals, strict=True)
    )
    return GravityCalibration(
        moments,
        arm=arm,
        date=datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        mode=mode,
        model=model,
        poses=records,
        residual_rms=rms,
        settings=asdict(st),
    )


def _hold_poses(
    session: ArmSession,
    poses: Sequence[Vec2],
    st: ProcedureSettings,
    measured_q: list[Vec2],
    measured_tau: list[Vec2],
    sides_of: list[tuple[Vec2, Vec2]],
    progress: Callable[[str], None],
) -> None:
    """Hold each pose from both sides, appending each pose's mean pose, torque and sides as it is done."""
    for i, target in enumerate(poses):
        sides: list[tuple[Vec2, Vec2]] = []
        for sign in (-1.0, 1.0):
            start = (target[0] + sign * st.approach_rad[0], target[1] + sign * st.approach_rad[1])
            session.wait(session.move_to(start, st.travel_speed) + 0.2)
            session.wait(session.move_to(target, st.approach_speed) + st.settle_s)
            sides.append(session.average(st.hold_s))
        (qa, ta), (qb, tb) = sides
        q = (0.5 * (qa[0] + qb[0]), 0.5 * (qa[1] + qb[1]))
        tau = (0.5 * (ta[0] + tb[0]), 0.5 * (ta[1] + tb[1]))
        measured_q.append(q)
        measured_tau.append(tau)
        sides_of.append((ta, tb))
        progress(
            f"pose {i + 1}/{len(poses)} q = [{q[0]:+.4f}, {q[1]:+.4f}] rad: holding torque "
            f"[{tau[0]:+.3f}, {tau[1]:+.3f}] N m "
            f"(sides differ by [{tb[0] - ta[0]:+.3f}, {tb[1] - ta[1]:+.3f}])"
        )
