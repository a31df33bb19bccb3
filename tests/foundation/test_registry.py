"""The controller registry is the one list of names: the factory, the daemon's RPC schemas, the CLI's
choices and the dashboard's selector all come from it."""

from __future__ import annotations

from typing import Any

import pytest

from wamrt.api.schemas import load_schema
from wamrt.control.factory import CONTROLLER_NAMES, CONTROLLERS, TRACKING_NAMES, make_controller
from wamrt.settings import ConfigError

SCHEMAS = ("state", "rpc_get_reply", "rpc_set_controller_request", "rpc_set_controller_reply")


def _controller_enums(node: Any) -> list[list[str]]:
    """Every enum in a schema that lists controller names (one that contains "smc")."""
    found = []
    if isinstance(node, dict):
        enum = node.get("enum")
        if isinstance(enum, list) and "smc" in enum:
            found.append(enum)
        for v in node.values():
            found += _controller_enums(v)
    elif isinstance(node, list):
        for v in node:
            found += _controller_enums(v)
    return found


@pytest.mark.parametrize("name", SCHEMAS)
def test_the_published_schemas_list_the_registrys_controllers(name: str) -> None:
    enums = _controller_enums(load_schema(name))
    assert enums, f"{name}: no controller enum"
    for enum in enums:
        assert set(enum) - {None} == set(CONTROLLER_NAMES), (name, enum)


def test_every_registered_controller_builds_from_its_settings_and_the_rest_is_refused() -> None:
    for name, entry in CONTROLLERS.items():
        c = make_controller(name, None, {name: {}})
        assert c.name == name and isinstance(c, entry.build)  # type: ignore[arg-type]
    assert set(TRACKING_NAMES) == {"smc", "id", "position"}
    with pytest.raises(ConfigError, match=r"unknown controller 'pid'.*smc, id, position, gravity, idle"):
        make_controller("pid")
    with pytest.raises(ConfigError, match=r"unknown key 'controller\.smc\.gain'"):
        make_controller("smc", None, {"smc": {"gain": 1.0}})


def test_the_cli_and_the_dashboard_offer_the_registrys_names() -> None:
    from dashboard.app import CONTROLLERS as DASHBOARD_CHOICES
    from wamrt.cli import build_parser

    assert DASHBOARD_CHOICES == CONTROLLER_NAMES
    parser = build_parser()
    with pytest.raises(SystemExit):
        parser.parse_args(["experiment", "--controller", "pid"])
    args = parser.parse_args(["experiment", "--controller", CONTROLLER_NAMES[-1]])
    assert args.controller == CONTROLLER_NAMES[-1]
