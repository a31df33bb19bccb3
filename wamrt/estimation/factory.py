"""Build an observer from the scenario's ``[observer]`` table.

Table layout (every key optional):

    [observer]
    kind = "hosm"                 # which kind the flat keys below configure (default "hosm")
    discretisation = "implicit"   # flat keys: settings of ``kind``
    [observer.adaptation]         # (nested tables of that kind, e.g. the HOSM adaptation)
    law = "bounded"
    [observer.gmo]                # per-kind sub-tables: settings of that kind, applied after the flat keys
    K_O = [50.0, 50.0]
    [observer.fd]
    cutoff = 180.0

``make_observer(kind, ...)`` uses the flat keys only when ``kind`` equals the table's ``kind``, then that
kind's sub-table; every part of the table is validated whichever kind is built, so a typo anywhere is a
ConfigError naming the key. The GMO with ``velocity = "hosm"`` uses the HOSM settings of the same table.
"""

from __future__ import annotations

from typing import Any, Literal

from wamrt.estimation.base import Observer
from wamrt.estimation.finite_difference import FiniteDifferenceObserver
from wamrt.estimation.hosm_observer import HosmObserver
from wamrt.estimation.momentum_observer import MomentumObserver
from wamrt.estimation.settings import FdSettings, GmoSettings, HosmSettings
from wamrt.model.model import PlanarWamModel
from wamrt.settings import ConfigError, Settings, load

ObserverKind = Literal["hosm", "gmo", "fd"]
OBSERVER_SETTINGS: dict[ObserverKind, type[Settings]] = {
    "hosm": HosmSettings,
    "gmo": GmoSettings,
    "fd": FdSettings,
}
"""The registry: each kind's settings type (``wamrt.estimation.settings``), in the order offered."""
KINDS: tuple[ObserverKind, ...] = tuple(OBSERVER_SETTINGS)


def _check_kind(kind: object, where: str) -> ObserverKind:
    if kind not in KINDS:
        raise ConfigError(f"{where}: unknown observer kind {kind!r} (known: {', '.join(KINDS)})")
    return kind


def observer_settings(kind: str, table: dict[str, Any] | None = None) -> Any:
    """The validated settings of ``kind`` from an ``[observer]`` table (see module doc)."""
    k = _check_kind(kind, "make_observer")
    tbl = dict(table or {})
    table_kind = _check_kind(tbl.pop("kind", "hosm"), "observer.kind")
    subs = {name: tbl.pop(name) for name in KINDS if name in tbl}
    built: dict[str, Any] = {}
    for name in KINDS:
        cls = OBSERVER_SETTINGS[name]
        s = load(tbl, cls, "observer") if name == table_kind else cls()
        if name in subs:
            s = load(subs[name], cls, f"observer.{name}", base=s)
        built[name] = s
    return built[k]


def make_observer(kind: str, model: PlanarWamModel, table: dict[str, Any] | None, rate_hz: float) -> Observer:
    """An observer of ``kind`` ("hosm", "gmo" or "fd") on the nominal ``model``, configured by the
    scenario's ``[observer]`` table, for a control loop at ``rate_hz`` (Hz; checked, the observers take
    dt on every update). Raises ConfigError for unknown kinds, keys or values."""
    if not (isinstance(rate_hz, int | float) and rate_hz > 0.0):
        raise ConfigError(f"make_observer: rate_hz must be positive, got {rate_hz!r}")
    k = _check_kind(kind, "make_observer")
    s = observer_settings(k, table)
    if k == "hosm":
        return HosmObserver(model, s)
    if k == "fd":
        return FiniteDifferenceObserver(s)
    velocity: Observer
    if s.velocity == "hosm":
        velocity = HosmObserver(model, observer_settings("hosm", table))
    else:
        velocity = FiniteDifferenceObserver(observer_settings("fd", table))
    return MomentumObserver(model, velocity, s)
