"""make_observer: kinds, table layout, errors naming the key."""

from __future__ import annotations

import tomllib

import pytest

from wamrt.config import ConfigError
from wamrt.estimation.factory import make_observer, observer_settings
from wamrt.estimation.finite_difference import FiniteDifferenceObserver
from wamrt.estimation.hosm_observer import HosmObserver
from wamrt.estimation.momentum_observer import MomentumObserver
from wamrt.model import DATASHEET_PARAMS, PlanarWamModel

MODEL = PlanarWamModel.from_params(DATASHEET_PARAMS)

TOML = """
[observer]
kind = "hosm"
discretisation = "homogeneous"
L = [30.0, 300.0]
[observer.adaptation]
law = "paper"
[observer.gmo]
K_O = [40.0, 60.0]
velocity = "hosm"
[observer.fd]
cutoff = 150.0
"""


def test_defaults() -> None:
    assert isinstance(make_observer("hosm", MODEL, {}, 500.0), HosmObserver)
    assert isinstance(make_observer("gmo", MODEL, None, 500.0), MomentumObserver)
    assert isinstance(make_observer("fd", MODEL, {}, 500.0), FiniteDifferenceObserver)
    s = observer_settings("hosm", {})
    assert s.discretisation == "implicit" and s.adaptation.law == "bounded"


def test_toml_table() -> None:
    table = tomllib.loads(TOML)["observer"]
    h = observer_settings("hosm", table)
    assert h.discretisation == "homogeneous" and h.L == (30.0, 300.0) and h.adaptation.law == "paper"
    g = make_observer("gmo", MODEL, table, 1000.0)
    assert isinstance(g, MomentumObserver) and g.settings.K_O == (40.0, 60.0)
    assert isinstance(g.velocity, HosmObserver) and g.velocity.settings.L == (30.0, 300.0)
    f = make_observer("fd", MODEL, table, 1000.0)
    assert isinstance(f, FiniteDifferenceObserver) and f.settings.cutoff == 150.0


@pytest.mark.parametrize(
    ("kind", "table", "match"),
    [
        ("kalman", {}, "unknown observer kind 'kalman'"),
        ("hosm", {"kind": "ekf"}, "observer.kind"),
        ("hosm", {"Ll": [1.0, 2.0]}, "observer.Ll"),
        ("fd", {"Ll": [1.0, 2.0]}, "observer.Ll"),  # validated whichever kind is built
        ("hosm", {"gmo": {"KO": 3.0}}, "observer.gmo.KO"),
        ("hosm", {"adaptation": {"law": "magic"}}, "observer.adaptation.law"),
        ("hosm", {"discretisation": "rk4"}, "observer.discretisation"),
        ("gmo", {"gmo": {"K_O": [0.0, 1.0]}}, "K_O"),
        ("hosm", {"fd": 3}, "observer.fd: expected a table"),
    ],
)
def test_errors_name_the_key(kind: str, table: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make_observer(kind, MODEL, table, 500.0)


def test_rate_checked() -> None:
    with pytest.raises(ConfigError, match="rate_hz"):
        make_observer("hosm", MODEL, {}, 0.0)
