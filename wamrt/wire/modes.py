"""The daemon's modes and the task's phases: closed sets of names that the loop uses as typed values and the
telemetry publishes as strings (``wam/<arm>/state``'s ``mode`` and ``phase``).

Both are ``StrEnum``: a member compares equal to its published string (``Mode.IDLE == "idle"``), so a reader
of the JSON and the loop speak the same names.
"""

from __future__ import annotations

from enum import StrEnum


class Mode(StrEnum):
    """What the daemon is doing with the arm."""

    DISCONNECTED = "disconnected"
    """Start-up not done or failed (retried once a second); nothing is commanded."""
    IDLE = "idle"
    """The safety puck is idle (the motor pucks ignore torques); the daemon sends the holding torque."""
    ACTIVE = "active"
    """The safety puck is active and the selected controller runs."""
    FAULT = "fault"
    """Zero torque, motor pucks idle, until the operator resets the fault."""


class Phase(StrEnum):
    """The segment of the daemon's task this cycle (``wamrt.rt.sequencer``)."""

    NONE = "none"
    """No task: the arm is not active, or the reference holds the pose."""
    APPROACH = "approach"
    """The joint-space move from where the arm was activated to the task's start."""
    PAPER = "paper"
    """The paper's motion (free space, then the surface)."""
    STOP = "stop"
    """The short Cartesian stop after it."""
    RETURN = "return"
    """The joint-space move back to the task's start."""
    POSE = "pose"
    """A joint-space move to a pose the operator asked for (``rpc/move_to``, ``wamrt calibrate``) and the
    hold there in joint position control, until the task is resumed (``rpc/resume_task``)."""


MODES = tuple(m.value for m in Mode)
"""The modes' published names."""
PHASES = tuple(p.value for p in Phase)
"""The phases' published names."""
