"""The supervisor: the daemon's mode, its faults and the safety limits, as pure logic (no bus, no threads).

Each cycle the loop asks it what the arm may do (:meth:`Supervisor.review` of the driver's reading, then
:meth:`Supervisor.check_motion` and :meth:`Supervisor.check_output` of the estimates and the torque); the
torque that leaves for the bus passes its :class:`TorqueLimit`. The mode changes here and nowhere else
(the supervisor's ``_enter``), and every change is reported through the ``report`` callback as an event.

Faults latch: the mode stays ``fault`` (zero torque, motor pucks idle) until :meth:`Supervisor.reset`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from enum import Enum, StrEnum
from typing import Any

from wamrt.model.linalg2 import Vec2
from wamrt.protocol.host_driver import EventKind, JointReading
from wamrt.protocol.properties import SafetyMode
from wamrt.wire.modes import Mode

log = logging.getLogger(__name__)

ZERO: Vec2 = (0.0, 0.0)


class FaultKind(StrEnum):
    """Why the daemon stopped the arm."""

    ESTOP = "estop"
    """The safety puck is in E-stop (its pendant, or a host's SET MODE 0)."""
    SAFETY = "safety"
    """The safety puck reported a fault (velocity, torque, heartbeat, ...)."""
    REPLIES_LOST = "replies_lost"
    """No position reply at all for ``loop.hold_cycles`` cycles (the driver's count)."""
    INCOMPLETE = "incomplete"
    """Incomplete position replies for more than ``loop.hold_cycles`` cycles in a row."""
    VELOCITY = "velocity"
    """An estimated joint rate beyond ``safety.velocity_limit``."""
    WORKSPACE = "workspace"
    """The tool point outside ``safety.workspace_x`` / ``workspace_z``."""
    NON_FINITE = "non_finite"
    """A torque or a force estimate that is not a finite number."""
    CONTROLLER = "controller"
    """The gravity compensation, the last fallback, raised."""


class Fault:
    """A latched fault: its kind and the reason shown to the operator."""

    def __init__(self, kind: FaultKind, reason: str, t: float) -> None:
        self.kind = kind
        self.reason = reason
        self.t = t
        """When it was raised, s on the daemon's clock."""


class Verdict(Enum):
    """What a cycle may do with the arm, after :meth:`Supervisor.review`."""

    STOP = "stop"
    """Fault: zero torque."""
    HOLD = "hold"
    """An incomplete reading: send the last command again, feed the observer nothing."""
    IDLE = "idle"
    """The safety puck is not active: the holding torque; the observer restarts at activation."""
    ACTIVATE = "activate"
    """The safety puck has just become active (or the daemon has just come up active): start the task."""
    RUN = "run"
    """Active: estimate, sequence, control."""


class Limits:
    """The safety limits of ``[safety]`` and ``[loop] hold_cycles`` as plain numbers."""

    def __init__(
        self,
        torque: Vec2,
        velocity: Vec2,
        workspace_x: Vec2,
        workspace_z: Vec2,
        hold_cycles: int,
    ) -> None:
        self.torque = torque
        """Per joint, N m."""
        self.velocity = velocity
        """Per joint, rad/s."""
        self.workspace_x = workspace_x
        """Tool point x range (world), m."""
        self.workspace_z = workspace_z
        """Tool point z range (world), m."""
        self.hold_cycles = hold_cycles
        """Incomplete readings in a row tolerated before a fault."""


class TorqueLimit:
    """The one clamp every torque passes on its way to the bus (``[safety] torque_limit``)."""

    def __init__(self, limit: Vec2) -> None:
        self.limit = limit
        self.clamped_cycles = 0
        """Torques that were clamped, since start."""

    def clamp(self, tau: Vec2) -> Vec2:
        """``tau`` (N m) within +-limit per joint."""
        a, b = self.limit
        out = (max(-a, min(a, tau[0])), max(-b, min(b, tau[1])))
        if out != tau:
            self.clamped_cycles += 1
        return out


class Supervisor:
    """Mode, faults, limits. ``report(kind, detail)`` receives every mode change and fault as an event."""

    def __init__(self, limits: Limits, report: Callable[[str, dict[str, Any]], None]) -> None:
        self.limits = limits
        self.torque = TorqueLimit(limits.torque)
        self._report = report
        self.mode: Mode = Mode.DISCONNECTED
        self.fault: Fault | None = None
        self.new_fault = False
        """A fault was raised since the loop last cleared this (it idles the motor pucks once)."""
        self.incomplete_in_row = 0
        self.incomplete_cycles = 0
        """Cycles whose reading was incomplete (a missing or stale puck), since start."""
        self.t_incomplete = -math.inf
        """The time of the last incomplete reading, s."""
        self.idle_requested = False
        """The operator idled the arm and the safety puck has not been seen idle since."""

    @property
    def reason(self) -> str:
        """The fault's reason ("" when there is none)."""
        return self.fault.reason if self.fault is not None else ""

    def _enter(self, mode: Mode) -> None:
        if mode is not self.mode:
            old = self.mode
            self.mode = mode
            self._report("mode", {"from": old.value, "to": mode.value})

    def fail(self, kind: FaultKind, reason: str, t: float) -> None:
        """Raise a fault (the first one latches; a later E-stop is added to its reason)."""
        f = self.fault
        if self.mode is Mode.FAULT and f is not None:
            if kind is FaultKind.ESTOP and "estop" not in f.reason:
                # An E-stop learnt after the fault it caused (the pendant's PEN fault can arrive before the
                # safety MODE): the operator must see it, since a reset cannot succeed until it is released.
                f.reason = f"{f.reason}; estop"
                self._report("fault", {"reason": f.reason})
                log.warning("fault: %s", f.reason)
            return
        self.fault = Fault(kind, reason, t)
        self.new_fault = True
        self._enter(Mode.FAULT)
        self._report("fault", {"reason": reason})
        log.warning("fault: %s", reason)

    def connected(self) -> None:
        """The bus session came up: idle until the safety puck says otherwise."""
        self.incomplete_in_row = 0
        self._enter(Mode.IDLE)

    def disconnect(self) -> None:
        """The bus session is to be started again."""
        self._enter(Mode.DISCONNECTED)

    def reset(self, link_lost: bool) -> None:
        """Clear the fault: idle (or disconnected when the bus must be started again)."""
        self.fault = None
        self.incomplete_in_row = 0  # the lost-reply count of the fault just cleared must not fault again
        self._enter(Mode.DISCONNECTED if link_lost else Mode.IDLE)

    def request_idle(self) -> None:
        """The operator idled the arm: idle from now on, whatever the safety puck says, until it has been
        idle (its MODE poll follows within ``loop.safety_poll_ms``) or :meth:`resume`."""
        self.idle_requested = True
        self._enter(Mode.IDLE)

    def resume(self) -> None:
        """Withdraw an operator's idle: with the safety puck still active, the next cycle activates."""
        self.idle_requested = False

    def review(self, reading: JointReading, t: float) -> Verdict:
        """What this cycle may do, from the driver's reading (``t``: the cycle's time, s)."""
        for ev in reading.events:
            if ev.kind is EventKind.ESTOP:
                self.fail(FaultKind.ESTOP, "estop", t)
            elif ev.kind is EventKind.SAFETY_FAULT:
                self.fail(FaultKind.SAFETY, f"safety puck fault: {ev.value}", t)
            elif ev.kind is EventKind.REPLIES_LOST and self.mode is not Mode.FAULT:
                self.fail(FaultKind.REPLIES_LOST, f"no position replies for {ev.value} cycles", t)
        if reading.estop and self.mode is not Mode.FAULT and self.mode is not Mode.DISCONNECTED:
            self.fail(FaultKind.ESTOP, "estop", t)
        if self.mode is Mode.FAULT:
            return Verdict.STOP
        if reading.fresh != 0xF:
            # Missing or stale pucks (PARTIAL: a stale motor of the J2/J3 pair makes J2 wrong) are a missing
            # measurement: nothing is estimated, the last command goes out again, too many in a row fault.
            self.incomplete_in_row += 1
            self.incomplete_cycles += 1
            self.t_incomplete = t
            if self.incomplete_in_row > self.limits.hold_cycles:
                n = self.incomplete_in_row
                self.fail(FaultKind.INCOMPLETE, f"no complete position reply for {n} cycles", t)
                return Verdict.STOP
            return Verdict.HOLD
        self.incomplete_in_row = 0
        if reading.safety_mode != SafetyMode.ACTIVE or self.idle_requested:
            if reading.safety_mode != SafetyMode.ACTIVE:
                self.idle_requested = False
            self._enter(Mode.IDLE)
            return Verdict.IDLE
        if self.mode is not Mode.ACTIVE:
            self._enter(Mode.ACTIVE)
            return Verdict.ACTIVATE
        return Verdict.RUN

    def check_motion(self, qd_hat: Vec2, x: Vec2, t: float) -> bool:
        """False (and a fault) when the estimated joint rates (rad/s) or the tool point (m) leave limits."""
        lim = self.limits
        vl = lim.velocity
        if abs(qd_hat[0]) > vl[0] or abs(qd_hat[1]) > vl[1]:
            reason = f"joint velocity limit exceeded: {qd_hat[0]:.2f}, {qd_hat[1]:.2f} rad/s"
            self.fail(FaultKind.VELOCITY, reason, t)
            return False
        wx, wz = lim.workspace_x, lim.workspace_z
        if not (wx[0] <= x[0] <= wx[1] and wz[0] <= x[1] <= wz[1]):
            self.fail(FaultKind.WORKSPACE, f"workspace limit: tool at ({x[0]:.3f}, {x[1]:.3f}) m", t)
            return False
        return True

    def check_output(self, tau: Vec2, f_hat: Vec2, t: float) -> bool:
        """False (and a fault) when the torque (N m) or the force estimate (N) is not finite."""
        if (
            math.isfinite(tau[0])
            and math.isfinite(tau[1])
            and math.isfinite(f_hat[0])
            and math.isfinite(f_hat[1])
        ):
            return True
        self.fail(FaultKind.NON_FINITE, "non-finite value in the loop", t)
        return False
