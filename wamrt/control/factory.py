"""Build a controller by name from a scenario's or config's ``[controller]`` table.

The table holds one sub-table per controller name (``[controller.smc]``, ``[controller.id]``, ...); each
sub-table's keys are the fields of that controller's settings dataclass. Unknown names and keys raise
``ConfigError`` naming them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wamrt.control.base import Controller
from wamrt.control.gravity import GravityController, GravitySettings
from wamrt.control.id_impedance import IdImpedanceController, IdImpedanceSettings
from wamrt.control.idle import IdleController, IdleSettings
from wamrt.control.joint_move import JointMoveController, JointMoveSettings
from wamrt.control.position import PositionController, PositionSettings
from wamrt.control.smc_impedance import SmcImpedanceController, SmcImpedanceSettings
from wamrt.model.model import PlanarWamModel
from wamrt.settings import ConfigError, build_dataclass


@dataclass(frozen=True, slots=True)
class ControllerEntry:
    """One operator-selectable controller: how to build it, its settings type, what it is."""

    build: Callable[[Any], Controller]
    """The controller class (called with its settings)."""
    settings: type[Any]
    """Its ``[controller.<name>]`` settings dataclass."""
    tracking: bool
    """It follows the reference: the daemon moves the arm between runs of the task in joint space
    (``make_mover``) while it is selected; the others leave the arm to the operator."""
    summary: str


CONTROLLERS: dict[str, ControllerEntry] = {
    "smc": ControllerEntry(
        SmcImpedanceController, SmcImpedanceSettings, True, "sliding-mode impedance control (the paper's)"
    ),
    "id": ControllerEntry(IdImpedanceController, IdImpedanceSettings, True, "inverse-dynamics impedance"),
    "position": ControllerEntry(PositionController, PositionSettings, True, "joint-space position control"),
    "gravity": ControllerEntry(GravityController, GravitySettings, False, "gravity compensation only"),
    "idle": ControllerEntry(IdleController, IdleSettings, False, "zero torque"),
}
"""The registry: the names the daemon, the CLI, the dashboard and the RPC schemas offer, in this order."""
CONTROLLER_NAMES = tuple(CONTROLLERS)
"""Names ``make_controller`` accepts (the operator's choices)."""
TRACKING_NAMES = tuple(name for name, entry in CONTROLLERS.items() if entry.tracking)
"""Controllers that follow the reference (:attr:`ControllerEntry.tracking`)."""
MOVER_NAME = "move"
"""The ``[controller]`` sub-table of the joint-space move (``JointMoveSettings``); not an operator's
choice."""


def _check_table(table: dict[str, Any]) -> None:
    for key, value in table.items():
        if key not in CONTROLLER_NAMES and key != MOVER_NAME:
            raise ConfigError(
                f"unknown key 'controller.{key}' (expected sub-tables named "
                f"{', '.join((*CONTROLLER_NAMES, MOVER_NAME))})"
            )
        if not isinstance(value, dict):
            raise ConfigError(f"controller.{key}: expected a table, got {value!r}")


def make_mover(model: PlanarWamModel, table: dict[str, Any] | None = None) -> JointMoveController:
    """The joint-space move on ``model`` with settings from ``table["move"]``."""
    table = dict(table or {})
    _check_table(table)
    try:
        settings = build_dataclass(JointMoveSettings, table.get(MOVER_NAME, {}), "controller.move")
        return JointMoveController(model, settings)
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(str(e)) from e


def make_controller(
    name: str, model: PlanarWamModel | None = None, table: dict[str, Any] | None = None
) -> Controller:
    """The controller ``name`` (smc|id|position|gravity|idle) with settings from ``table[name]``.

    ``model`` is accepted for interface symmetry with the observer factory: controllers take the nominal
    model's terms per cycle from ``ControlInput.terms`` and hold no model of their own.
    """
    del model
    table = dict(table or {})
    _check_table(table)
    if name not in CONTROLLER_NAMES:
        raise ConfigError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
    sub = table.get(name, {})
    section = f"controller.{name}"
    try:
        entry = CONTROLLERS[name]
        return entry.build(build_dataclass(entry.settings, sub, section))
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(str(e)) from e
