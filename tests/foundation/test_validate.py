"""One validator: every name a configuration chooses is a closed choice equal to its registry, and a file is
checked whole (its ``[controller.*]`` and ``[observer.*]`` tables too), every problem reported with its key
path, by ``wamrt config --check`` and by every command that reads the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from wamrt import config
from wamrt.cli import main
from wamrt.compensator.artifacts import NOMINAL_KINDS
from wamrt.config import ConfigError, ProcessConfig
from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.estimation.factory import KINDS
from wamrt.protocol.bus import MULTICAST_SCOPES, open_bus
from wamrt.validate import load_config, load_scenario

BAD = """\
[daemon]
controller = "smcc"

[controller.smc]
K_g = -1

[observer.hosm]
Lx = 1
"""
BAD_PROBLEMS = [
    "daemon.controller: expected one of 'smc', 'id', 'position', 'gravity', 'idle', got 'smcc'",
    "controller.smc.K_g: expected a list, got -1",
    "unknown key 'observer.hosm.Lx' (known: L, ratios, k1, k2, discretisation, filtering, adaptation, "
    "use_compensator, singular_threshold, max_damping, force_cutoff, friction, friction_smoothing, "
    "stribeck_smoothing)",
]


def test_the_configuration_s_choices_are_the_registries() -> None:
    assert config.CONTROLLER_NAMES == CONTROLLER_NAMES
    assert config.OBSERVER_KINDS == KINDS
    assert set(config.NOMINAL_MODELS) == set(NOMINAL_KINDS)
    assert config.MULTICAST_SCOPES == MULTICAST_SCOPES


def test_every_bus_interface_is_one_open_bus_knows() -> None:
    """``open_bus`` refuses names outside its interfaces; each configured name gets past that check (the
    socketcan and udp ones may then fail on this machine's devices, not on the name)."""
    with pytest.raises(ValueError, match="unsupported interface"):
        open_bus("can")
    for name in config.BUS_INTERFACES:
        try:
            open_bus(name, port=45999).shutdown()
        except OSError:
            assert name in ("socketcan", "auto")


def test_the_issue_s_three_mistakes_are_refused_together_naming_the_file(tmp_path: Path) -> None:
    f = tmp_path / "wamrt.toml"
    f.write_text(BAD)
    with pytest.raises(ConfigError) as e:
        load_config(f)
    assert e.value.problems == [f"{f}: {p}" for p in BAD_PROBLEMS]


@pytest.mark.parametrize(
    ("toml", "problem"),
    [
        ('[daemon]\nobserver = "hosn"', "daemon.observer: expected one of 'hosm', 'gmo', 'fd', got 'hosn'"),
        ('[daemon]\nreference = "loop"', "daemon.reference: expected one of 'paper-loop', 'hold', got"),
        ('[bus]\ninterface = "can0"', "bus.interface: expected one of 'auto', 'socketcan', 'udp_multicast'"),
        ('[bus]\nmulticast_scope = "lan"', "bus.multicast_scope: expected one of 'host', 'network', got"),
        ('[telemetry]\npublisher = "proc"', "telemetry.publisher: expected one of 'process', 'thread'"),
        ('[daemon]\nmodel = "identifed"', "daemon.model: expected one of 'identified', 'identified_coulomb'"),
        ('[daemon]\ncompensator = "defualt"', "daemon.compensator: expected 'default', '' (none) or a path"),
        ('[observer]\nkind = "hosn"', "observer.kind: expected one of 'hosm', 'gmo', 'fd', got 'hosn'"),
        ("[observer.gmo]\nK_O = [0, 1]", "observer.K_O: must be positive"),
        ("[controller.smcc]\nK_g = [1, 1]", "unknown key 'controller.smcc' (known: smc, id, position,"),
        ("[controller.move]\nfriction_band = 0", "controller.move.friction_band: must be > 0"),
    ],
)
def test_each_name_and_sub_table_is_checked_when_read(tmp_path: Path, toml: str, problem: str) -> None:
    f = tmp_path / "c.toml"
    f.write_text(toml + "\n")
    with pytest.raises(ConfigError) as e:
        load_config(f)
    (line,) = e.value.problems
    assert line.startswith(f"{f}: {problem}"), line


def test_a_valid_file_loads_with_its_values(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text('[daemon]\ncontroller = "id"\nmodel = "datasheet"\n[observer.gmo]\nK_O = [20, 30]\n')
    cfg = load_config(f, artifacts=True)
    assert (cfg.daemon.controller, cfg.daemon.model) == ("id", "datasheet")
    assert cfg.observer == {"gmo": {"K_O": [20, 30]}}
    assert load_config(None, artifacts=True) == ProcessConfig()


def test_artifacts_checks_that_the_model_and_network_files_load(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text(f'[daemon]\nmodel = "{tmp_path}/none.json"\ncompensator = "{tmp_path}/nn.json"\n')
    (tmp_path / "nn.json").write_text("{}")
    assert load_config(f).daemon.model == f"{tmp_path}/none.json"  # names are checked, files not read
    with pytest.raises(ConfigError) as e:
        load_config(f, artifacts=True)
    model, network = e.value.problems
    assert model.startswith(f"{f}: daemon.model: cannot load '{tmp_path}/none.json'")
    assert "No such file" in model
    assert network.startswith(f"{f}: daemon.compensator: cannot load '{tmp_path}/nn.json'")


def test_a_scenario_s_sub_tables_are_checked_too(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('[controller.smc]\nswitching = "signum"\n[observer]\nfiltering = 9\n')
    with pytest.raises(ConfigError) as e:
        load_scenario(f)
    assert e.value.problems == [
        f"{f}: controller.smc.switching: expected one of 'sign', 'boundary', 'implicit', got 'signum'",
        f"{f}: observer.filtering: expected an integer 0..3, got 9",
    ]


def test_config_check_reports_every_problem_and_exits_0_only_when_valid(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(BAD)
    assert main(["config", "--check", str(bad)]) == 2
    out = capsys.readouterr()
    assert out.err.splitlines() == [f"wamrt config: {bad}: {p}" for p in BAD_PROBLEMS] and out.out == ""
    good = tmp_path / "good.toml"
    good.write_text('[daemon]\ncontroller = "gravity"\n')
    assert main(["config", "--check", str(good)]) == 0
    assert capsys.readouterr().out == f"{good}: valid\n"
    assert main(["config", "--check", str(tmp_path / "none.toml")]) == 2
    assert capsys.readouterr().err == f"wamrt config: {tmp_path / 'none.toml'}: no such file\n"
