"""The configuration library (wamrt.settings): msgspec's conversion with the project's key-path messages."""

from __future__ import annotations

import math

import msgspec
import pytest

from wamrt.config import AuthSettings, EmulatorSettings, ProcessConfig, Scenario, config_from_table
from wamrt.control.factory import make_controller, make_mover
from wamrt.estimation.factory import observer_settings
from wamrt.model.model import PlanarWamModel
from wamrt.model.params import TRUE_PARAMS
from wamrt.settings import ConfigError, Settings, load, replace, to_table


class Inner(Settings, frozen=True):
    gain: tuple[float, float] = (1.0, 2.0)
    mode: str = "a"

    def __post_init__(self) -> None:
        if self.gain[0] < 0.0:
            # A plain ValueError: the loader adds the path.
            raise ValueError(f"must be >= 0, got {self.gain[0]}")


class Outer(Settings, frozen=True):
    rate: float = 1.0
    count: int = 0
    on: bool = False
    inner: Inner = msgspec.field(default_factory=Inner)
    many: tuple[Inner, ...] = ()


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"rte": 1.0}, "unknown key 'top.rte' (known: rate, count, on, inner, many)"),
        ({"inner": {"gian": [1, 2]}}, "unknown key 'top.inner.gian' (known: gain, mode)"),
        ({"rate": "fast"}, "top.rate: expected a number, got 'fast'"),
        ({"count": 1.5}, "top.count: expected an integer, got 1.5"),
        ({"count": True}, "top.count: expected an integer, got True"),
        ({"on": 1}, "top.on: expected true or false, got 1"),
        ({"inner": 3}, "top.inner: expected a table, got 3"),
        ({"inner": {"gain": [1.0]}}, "top.inner.gain: expected 2 values, got 1"),
        ({"inner": {"gain": [1.0, "x"]}}, "top.inner.gain[1]: expected a number, got 'x'"),
        ({"inner": {"gain": [-1.0, 0.0]}}, "top.inner: must be >= 0, got -1.0"),
        ({"many": [{}, {"gain": [1.0, math.inf]}]}, "top.many[1].gain[1]: must be finite, got inf"),
        ({"many": [{}, {"mode": 2}]}, "top.many[1].mode: expected a string, got 2"),
        ({"rate": math.nan}, "top.rate: must be finite, got nan"),
    ],
)
def test_messages_name_the_key_path(table: dict, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        load(table, Outer, "top")
    assert str(e.value) == message


def test_values_are_converted_and_defaults_kept() -> None:
    o = load({"rate": 2, "inner": {"gain": [3, 4]}, "many": [{"mode": "b"}]}, Outer, "top")
    assert o == Outer(rate=2.0, inner=Inner(gain=(3.0, 4.0)), many=(Inner(mode="b"),))
    assert isinstance(o.rate, float) and o.inner.gain == (3.0, 4.0)
    with pytest.raises(ConfigError, match="table: expected a table"):
        load([1], Outer)


def test_base_overlays_the_keys_given_and_keeps_the_rest() -> None:
    base = Outer(rate=5.0, count=3, inner=Inner(mode="z"))
    o = load({"count": 4, "inner": {"gain": [7, 8]}}, Outer, "top", base=base)
    assert (o.rate, o.count) == (5.0, 4)
    assert o.inner == Inner(gain=(7.0, 8.0))  # a key given replaces the base's value whole
    with pytest.raises(ConfigError, match=r"unknown key 'top\.cnt'"):
        load({"cnt": 4}, Outer, "top", base=base)


def test_a_post_init_that_names_its_key_is_passed_through() -> None:
    with pytest.raises(ConfigError) as e:
        load({"emulator": {"dof": 6}}, Scenario)
    assert str(e.value) == "emulator.dof: must be 4 or 7, got 6"
    with pytest.raises(ConfigError, match=r"^emulator\.payload_kg: must be a finite number >= 0"):
        EmulatorSettings(payload_kg=-1.0)


def test_a_dataclass_s_unknown_keys_are_refused_too() -> None:
    """msgspec ignores unknown keys of a dataclass (ProcessConfig, AuthSettings): the loader does not."""
    with pytest.raises(ConfigError, match=r"^unknown key 'auth\.tokenfile' \(known: token_file\)"):
        config_from_table({"auth": {"tokenfile": "x"}})
    with pytest.raises(ConfigError, match=r"^unknown key 'bogus' \(known: bus, loop,"):
        config_from_table({"bogus": {}})
    assert config_from_table({"auth": {"token_file": "/t"}}).auth == AuthSettings(token_file="/t")


def test_tables_round_trip() -> None:
    smc = {"smc": {"horizon": 2.0}}
    cfg = config_from_table({"zenoh": {"listen": ["tcp/127.0.0.1:1"]}, "controller": smc})
    table = cfg.to_table()
    assert table["zenoh"]["listen"] == ["tcp/127.0.0.1:1"] and table["controller"] == smc
    assert config_from_table(table) == cfg
    sc = Scenario(emulator=EmulatorSettings(start_q=(0.1, 0.2)))
    assert to_table(sc)["emulator"]["start_q"] == [0.1, 0.2]
    assert "start_q" not in to_table(Scenario())["emulator"]  # None: TOML has no null
    assert load(to_table(sc), Scenario) == sc


def test_replace_copies_structs_and_dataclasses() -> None:
    cfg = ProcessConfig()
    new = replace(cfg, auth=replace(cfg.auth, token_file="/x"), loop=replace(cfg.loop, rate_hz=250.0))
    assert (new.auth.token_file, new.loop.rate_hz) == ("/x", 250.0)
    assert (cfg.auth.token_file, cfg.loop.rate_hz) != ("/x", 250.0)


def test_every_controller_sub_table_is_validated_whichever_is_built() -> None:
    with pytest.raises(ConfigError, match=r"^controller\.smc\.K_g: expected a list, got 'x'"):
        make_controller("idle", None, {"smc": {"K_g": "x"}})
    with pytest.raises(ConfigError, match=r"^controller\.move\.friction_band: must be > 0"):
        make_controller("smc", None, {"move": {"friction_band": 0.0}})
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    assert make_mover(model, {"move": {"K_p": [1, 2]}}).settings.K_p == (1.0, 2.0)


def test_observer_sub_tables_name_their_path() -> None:
    with pytest.raises(ConfigError, match=r"^observer\.gmo\.K_O\[0\]: expected a number"):
        observer_settings("gmo", {"gmo": {"K_O": ["a", 1.0]}})
    s = observer_settings("hosm", {"L": [10, 100], "hosm": {"k1": [1, 2]}})
    assert (s.L, s.k1) == ((10.0, 100.0), (1.0, 2.0))


def test_problems_lists_every_error_of_a_table_not_only_the_first() -> None:
    from wamrt.settings import problems

    table = {"rte": 1.0, "count": 1.5, "inner": {"gain": [1.0], "mode": 2}, "on": 1}
    assert problems(table, Outer, "top") == [
        "unknown key 'top.rte' (known: rate, count, on, inner, many)",
        "top.count: expected an integer, got 1.5",
        "top.inner.gain: expected 2 values, got 1",
        "top.inner.mode: expected a string, got 2",
        "top.on: expected true or false, got 1",
    ]
    assert problems({"rate": 2.0, "inner": {"gain": [3.0, 4.0]}}, Outer, "top") == []
    assert problems(3, Outer, "top") == ["top: expected a table, got 3"]
    # A check across keys (__post_init__) shows once every key passes on its own.
    assert problems({"inner": {"gain": [-1.0, 0.0]}}, Outer, "top") == ["top.inner: must be >= 0, got -1.0"]


def test_a_literal_s_choices_are_listed_in_their_declared_order() -> None:
    from wamrt.config import DaemonSettings

    with pytest.raises(ConfigError) as e:
        load({"controller": "smcc"}, DaemonSettings, "daemon")
    choices = "'smc', 'id', 'position', 'gravity', 'idle'"
    assert str(e.value) == f"daemon.controller: expected one of {choices}, got 'smcc'"
