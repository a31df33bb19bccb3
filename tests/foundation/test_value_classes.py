"""The per-cycle value classes: plain classes (native when compiled) that behave as values."""

from __future__ import annotations

import ast
import math
from typing import Any

import pytest

from wamrt import native
from wamrt.control.base import ControlInput
from wamrt.control.impedance import ImpedanceParams
from wamrt.estimation.base import ObserverOutput
from wamrt.model import TRUE_PARAMS, PlanarWamModel
from wamrt.model.cartesian import CartesianTerms, cartesian_terms
from wamrt.model.dynamics import DynamicsTerms, compute_all_terms
from wamrt.protocol.host_driver import JointReading, LinkState
from wamrt.trajectory import CartesianRef

MODEL = PlanarWamModel.from_params(TRUE_PARAMS)


def _terms() -> DynamicsTerms:
    return compute_all_terms(MODEL, (0.3, 1.1), (0.2, -0.4))


def _reading(**over: Any) -> JointReading:
    kw: dict[str, Any] = dict(
        cycle=7,
        t=1.5,
        q=(0.0, 0.3, 0.0, 1.1),
        counts=(1, 2, 3, 4),
        fresh=0xF,
        replies=4,
        link=LinkState.OK,
        silent_cycles=0,
        safety_mode=None,
        pen=None,
        estop=False,
        rtt_s=1e-4,
        events=(),
    )
    kw.update(over)
    return JointReading(**kw)


def _input(**over: Any) -> ControlInput:
    ref = CartesianRef((0.1, 0.2), (0.0, 0.1), (0.0, -0.1))
    kw: dict[str, Any] = dict(
        t=0.5,
        dt=0.002,
        q=(0.3, 1.1),
        qd=(0.2, -0.4),
        f_ext=(1.0, -2.0),
        ref=ref,
        terms=_terms(),
        impedance=ImpedanceParams(),
    )
    kw.update(over)
    return ControlInput(**kw)


CASES: list[tuple[type, Any, Any, str]] = [
    (JointReading, lambda: _reading(), lambda: _reading(fresh=0x7), "fresh"),
    (
        ObserverOutput,
        lambda: ObserverOutput((1.0, 2.0), (3.0, 4.0), (5.0, 6.0), (7.0, 8.0)),
        lambda: ObserverOutput((1.0, 2.0), (3.0, 4.5), (5.0, 6.0), (7.0, 8.0)),
        "f_ext_hat",
    ),
    (
        CartesianRef,
        lambda: CartesianRef((0.1, 0.2), (0.0, 0.1), (0.0, -0.1)),
        lambda: CartesianRef((0.1, 0.2), (0.0, 0.1), (0.0, -0.2)),
        "xdd",
    ),
    (ControlInput, lambda: _input(), lambda: _input(dtau=(0.1, 0.0)), "dtau"),
    (
        DynamicsTerms,
        _terms,
        lambda: compute_all_terms(MODEL, (0.3, 1.1), (0.2, -0.5)),
        "F",
    ),
    (
        CartesianTerms,
        lambda: cartesian_terms(_terms()),
        lambda: CartesianTerms(*cartesian_terms(_terms()).fields()[:3], 0.5),
        "damping",
    ),
]


@pytest.mark.parametrize(("cls", "make", "other", "field"), CASES, ids=[c[0].__name__ for c in CASES])
def test_equal_exactly_when_every_field_is_and_unhashable(
    cls: type, make: Any, other: Any, field: str
) -> None:
    a, b, c = make(), make(), other()
    assert a is not b and a == b
    assert (a != b) is False
    assert a != c and getattr(a, field) != getattr(c, field)
    assert a != tuple(a.fields())  # a value, not a tuple
    with pytest.raises(TypeError):
        hash(a)
    text = repr(a)
    assert text.startswith(cls.__name__ + "(") and f"{field}=" in text
    assert [f"{k}=" in text for k in cls.FIELDS] == [True] * len(cls.FIELDS)
    assert a.fields() == tuple(getattr(a, k) for k in cls.FIELDS)


@pytest.mark.parametrize("cls", [c[0] for c in CASES], ids=[c[0].__name__ for c in CASES])
def test_fields_name_every_declared_attribute_and_constructor_argument(cls: type) -> None:
    """Equality and repr go by ``FIELDS``: a field left out of it would be ignored by ``==``. Read from the
    source, as a compiled class keeps neither its annotations nor its signature."""
    tree = ast.parse(native.source_path(cls.__module__).read_text())
    node = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls.__name__)
    declared = [
        a.target.id for a in node.body if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
    ]
    init = next(f for f in node.body if isinstance(f, ast.FunctionDef) and f.name == "__init__")
    assert list(cls.FIELDS) == declared == [a.arg for a in init.args.args[1:]]


def test_with_f_ext_replaces_only_the_force_estimate() -> None:
    inp = _input()
    out = inp.with_f_ext((0.0, 0.0))
    assert out.f_ext == (0.0, 0.0) and inp.f_ext == (1.0, -2.0)
    assert out == _input(f_ext=(0.0, 0.0))


def test_joint_reading_defaults_and_planar_view() -> None:
    r = _reading()
    assert r.wait_s == 0.0 and r.q_planar == (0.3, 1.1)
    assert math.isclose(_reading(wait_s=2e-5).wait_s, 2e-5)


def test_the_per_cycle_value_classes_are_native_when_the_build_is_used() -> None:
    """A dataclass's or NamedTuple's generated constructor runs interpreted even in a compiled module (a
    Python ``function``); a native class's is a slot wrapper. These are built several times per cycle."""
    if native.status()["compiled"] is not True:
        pytest.skip(f"no current compiled build ({native.stale_reason()})")
    for cls in (JointReading, ObserverOutput, CartesianRef, ControlInput, DynamicsTerms, CartesianTerms):
        assert type(cls.__init__).__name__ == "wrapper_descriptor", cls
