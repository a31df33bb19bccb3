"""Build a controller by name from a scenario's or config's ``[controller]`` table.

The table holds one sub-table per controller name (``[controller.smc]``, ``[controller.id]``, ...) and the
joint-space move's (``[controller.move]``); each sub-table's keys are the fields of that controller's
settings type (``wamrt.control.settings``). The table's type, :data:`ControllerTables`, is generated from
the registry; every sub-table is validated whichever controller is built, and unknown names, keys and
values raise ``ConfigError`` naming them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import msgspec

from wamrt.control.base import Controller
from wamrt.control.gravity import GravityController
from wamrt.control.id_impedance import IdImpedanceController
from wamrt.control.idle import IdleController
from wamrt.control.joint_move import JointMoveController
from wamrt.control.position import PositionController
from wamrt.control.settings import (
    GravitySettings,
    IdImpedanceSettings,
    IdleSettings,
    JointMoveSettings,
    PositionSettings,
    SmcImpedanceSettings,
)
from wamrt.control.smc_impedance import SmcImpedanceController
from wamrt.model.model import PlanarWamModel
from wamrt.settings import ConfigError, Settings, load


@dataclass(frozen=True, slots=True)
class ControllerEntry:
    """One operator-selectable controller: how to build it, its settings type, what it is."""

    build: Callable[[Any], Controller]
    """The controller class (called with its settings)."""
    settings: type[Settings]
    """Its ``[controller.<name>]`` settings type (``wamrt.control.settings``)."""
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


_TABLES: dict[str, type[Settings]] = {
    **{name: entry.settings for name, entry in CONTROLLERS.items()},
    MOVER_NAME: JointMoveSettings,
}
ControllerTables: type[msgspec.Struct] = msgspec.defstruct(
    "ControllerTables",
    [(name, cls, msgspec.field(default_factory=cls)) for name, cls in _TABLES.items()],
    bases=(Settings,),
    frozen=True,
    module=__name__,
)
"""The ``[controller]`` table's type: one field per registered controller, and ``move``."""


def controller_tables(table: dict[str, Any] | None) -> Any:
    """The validated settings of every controller in a ``[controller]`` table (a ``ControllerTables``)."""
    return load(table or {}, ControllerTables, "controller")


def make_mover(model: PlanarWamModel, table: dict[str, Any] | None = None) -> JointMoveController:
    """The joint-space move on ``model`` with settings from ``table["move"]``."""
    return JointMoveController(model, getattr(controller_tables(table), MOVER_NAME))


def make_controller(
    name: str, model: PlanarWamModel | None = None, table: dict[str, Any] | None = None
) -> Controller:
    """The controller ``name`` (smc|id|position|gravity|idle) with settings from ``table[name]``.

    ``model`` is accepted for interface symmetry with the observer factory: controllers take the nominal
    model's terms per cycle from ``ControlInput.terms`` and hold no model of their own.
    """
    del model
    tables = controller_tables(table)
    if name not in CONTROLLER_NAMES:
        raise ConfigError(f"unknown controller {name!r} (known: {', '.join(CONTROLLER_NAMES)})")
    return CONTROLLERS[name].build(getattr(tables, name))
