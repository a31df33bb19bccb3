"""The operator's requests to the daemon as typed commands: each validated once where it is made (the
``ControlDaemon`` request methods), then applied by the loop at a cycle boundary (:func:`execute`: what
each does to the supervisor, the controller manager, the task sequencer, the impedance ramp and the
safety puck).

A rejected request raises :class:`RequestRejectedError` (its message is the reason) and changes nothing.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wamrt.config import ProcessConfig
from wamrt.control.factory import CONTROLLER_NAMES, CONTROLLERS
from wamrt.control.impedance import ImpedanceParams
from wamrt.impedance_rules import NAMES, ImpedanceBounds
from wamrt.model.kinematics import forward_kinematics
from wamrt.model.linalg2 import Vec2
from wamrt.protocol.host_driver import HostDriver
from wamrt.protocol.properties import SafetyMode
from wamrt.rt.cycle import Cycle
from wamrt.rt.reference import JOINT_SPEED
from wamrt.rt.supervisor import FaultKind
from wamrt.wire.modes import Mode


class RequestRejectedError(ValueError):
    """A rejected operator request; the message is the reason."""


@dataclass(frozen=True, slots=True)
class SetController:
    """Switch to a registered controller (bumpless; deferred to the end of a joint-space move)."""

    name: str


@dataclass(frozen=True, slots=True)
class SetImpedance:
    """A new impedance target (ramped while active), already checked against the bounds."""

    target: ImpedanceParams


@dataclass(frozen=True, slots=True)
class ResetFault:
    """Clear a fault; the arm stays idle until it is activated."""


@dataclass(frozen=True, slots=True)
class EStop:
    """Host E-stop: SET MODE = 0 on the safety puck, zero torque, a fault until the pendant releases it."""


@dataclass(frozen=True, slots=True)
class Idle:
    """The daemon stops the controller (holding torque) and asks the safety puck to go idle."""


@dataclass(frozen=True, slots=True)
class Activate:
    """Resume the controller: at once if the safety puck is active, else ask it (SET MODE = 2)."""


@dataclass(frozen=True, slots=True)
class MoveTo:
    """A joint-space move to ``q`` (rad) peaking at ``speed`` (rad/s), then the hold of q in position control
    (``TaskSequencer.move_to``), already checked by :func:`move_request`."""

    q: Vec2
    speed: float


@dataclass(frozen=True, slots=True)
class ResumeTask:
    """End an operator's pose: the task starts again from where the arm rests."""


Command = SetController | SetImpedance | ResetFault | EStop | Idle | Activate | MoveTo | ResumeTask

POSE_LIMITS: tuple[tuple[float, float], tuple[float, float]] = ((-2.0, 2.0), (-0.9, 3.1))
"""The joint ranges an operator's pose must lie within, rad: the WAM's J2 and J4 stops."""


def move_request(q: object, speed: object, cfg: ProcessConfig, cycle: Cycle) -> MoveTo:
    """A checked :class:`MoveTo`: q two finite angles within ``POSE_LIMITS``, the tool inside the safety
    workspace there, speed within (0, ``JOINT_SPEED``] rad/s. Raises RequestRejectedError."""
    ok = (
        isinstance(q, list | tuple)
        and len(q) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in q)
    )
    if not ok:
        raise RequestRejectedError(f"q: expected two finite joint angles [q1, q2] (rad), got {q!r}")
    assert isinstance(q, list | tuple)
    target = (float(q[0]), float(q[1]))
    for i, (v, (lo, hi)) in enumerate(zip(target, POSE_LIMITS, strict=True)):
        if not lo <= v <= hi:
            raise RequestRejectedError(f"q[{i}] = {v} rad is outside the joint's range [{lo}, {hi}] rad")
    x = forward_kinematics(cycle.model, target)
    sl = cfg.safety
    if not (sl.workspace_x[0] < x[0] < sl.workspace_x[1] and sl.workspace_z[0] < x[1] < sl.workspace_z[1]):
        raise RequestRejectedError(f"the tool at q = {list(target)} would be outside the safety workspace")
    if isinstance(speed, bool) or not isinstance(speed, int | float) or not 0.0 < speed <= JOINT_SPEED:
        raise RequestRejectedError(f"speed: expected a number within (0, {JOINT_SPEED}] rad/s, got {speed!r}")
    return MoveTo(target, float(speed))


class Pending:
    """A command on its way to the loop, and its outcome."""

    def __init__(self, command: Command) -> None:
        self.command = command
        self.done = threading.Event()
        self.result: dict[str, Any] | None = None
        self.error: str | None = None


def imp_table(p: ImpedanceParams) -> dict[str, list[list[float]]]:
    """The impedance as JSON-ready 2x2 rows: M_d kg, B_d N s/m, K_d N/m."""
    return {k: [[m[0], m[1]], [m[2], m[3]]] for k, m in (("M_d", p.M_d), ("B_d", p.B_d), ("K_d", p.K_d))}


def safety_name(mode: SafetyMode | None) -> str:
    """The safety puck's MODE as the daemon reports it (estop, idle, active; unknown before start-up)."""
    return mode.name.lower() if mode is not None else "unknown"


def execute(
    c: Command,
    cycle: Cycle,
    driver: HostDriver | None,
    link_lost: bool,
    report: Callable[[str, dict[str, Any]], None],
) -> dict[str, Any]:
    """Apply ``c`` (in the loop thread, between two cycles); the result is the RPC's reply."""
    sup, mgr, seq, ramp = cycle.supervisor, cycle.manager, cycle.sequencer, cycle.ramp
    mode = sup.mode
    if isinstance(c, ResetFault):
        if mode is not Mode.FAULT:
            raise RequestRejectedError(f"no fault to reset (mode {mode.value})")
        sup.reset(link_lost)
        return {"mode": sup.mode.value}
    if isinstance(c, EStop):
        sup.fail(FaultKind.ESTOP, "estop (host)", cycle.t)  # zero torque this cycle, whatever the bus does
        if driver is not None:
            driver.request_estop()
        return {"mode": sup.mode.value, "fault": sup.reason}
    if mode is Mode.FAULT:
        raise RequestRejectedError(f"fault active ({sup.reason}): reset the fault first")
    if isinstance(c, SetController):
        if c.name != mgr.selected:
            defer = seq.moving and CONTROLLERS[c.name].tracking  # it takes over when the move ends
            if not defer:
                seq.end_move()
            mgr.select(c.name, now=not defer)
            report("controller", {"controller": c.name})
        return {"controller": c.name}
    if isinstance(c, SetImpedance):
        ramp.set_target(c.target)
        if mode is not Mode.ACTIVE:
            ramp.snap()
        report("params", {"impedance_target": imp_table(c.target)})
        return {"target": imp_table(ramp.target), "effective": imp_table(ramp.effective)}
    if isinstance(c, MoveTo | ResumeTask):
        if mode is not Mode.ACTIVE:
            raise RequestRejectedError(f"the arm is not active (mode {mode.value})")
        if isinstance(c, ResumeTask):
            seq.resume()
            return {"phase": seq.last.phase.value}
        duration = seq.move_to(cycle.q, c.q, c.speed)
        report("pose", {"q": list(c.q), "speed": c.speed, "duration_s": duration})
        return {"q": list(c.q), "duration_s": duration}
    if driver is None or mode is Mode.DISCONNECTED:
        raise RequestRejectedError("the bus session is not up")
    if isinstance(c, Idle):
        if mode is Mode.ACTIVE:
            sup.request_idle()  # the daemon's idle first: the holding torque from this cycle
            driver.request_idle()
        return {"mode": sup.mode.value}
    sup.resume()
    if driver.safety_mode != SafetyMode.ACTIVE:
        driver.request_active()
    return {"mode": sup.mode.value, "safety": safety_name(driver.safety_mode)}


def status(
    cycle: Cycle, cfg: ProcessConfig, driver: HostDriver | None, bounds: ImpedanceBounds
) -> dict[str, Any]:
    """The daemon's state as ``rpc/get`` answers it."""
    ramp, sl = cycle.ramp, cfg.safety
    return {
        "mode": cycle.supervisor.mode.value,
        "fault": cycle.supervisor.reason,
        "controller": cycle.manager.selected,
        "controllers": list(CONTROLLER_NAMES),
        "impedance": {"target": imp_table(ramp.target), "effective": imp_table(ramp.effective)},
        "impedance_bounds": {name: list(bounds.range(name)) for name in NAMES},
        "limits": {
            "torque": list(sl.torque_limit),
            "velocity": list(sl.velocity_limit),
            "workspace_x": list(sl.workspace_x),
            "workspace_z": list(sl.workspace_z),
        },
        "observer": {"kind": cfg.daemon.observer, "gains": cycle.estimator.observer.gains()},
        "rate_hz": cfg.loop.rate_hz,
        "energy_tank": ramp.tank is not None,
        "safety": safety_name(driver.safety_mode if driver is not None else None),
        "task": {
            "reference": cfg.daemon.reference,
            "time_scale": cycle.sequencer.time_scale,
            "vl2_m_s": driver.vl2_m_s if driver is not None else 0.0,
        },
    }
