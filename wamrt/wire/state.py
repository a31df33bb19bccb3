"""The daemon's state record: one declaration of the telemetry ``wam/<arm>/state`` carries.

:class:`Snapshot` is the declaration. Each field's annotation holds its Python type and a :class:`F`: what
it is, its unit and frame, where it goes in the JSON message (a dotted path) and whether a non-finite value
is part of its contract (published as null). Everything else is derived from it by :class:`StateLayout`,
once, at import:

- the loop's snapshot (the NamedTuple itself, built by the daemon every telemetry sample);
- the JSON message: :meth:`StateLayout.message` (a dict, for tests and lock-step runs) and
  :meth:`StateLayout.encode` (the publishers' bytes: one %-format of the fields, equal to
  ``payloads.dumps(message)`` byte for byte);
- the shared-memory record the publisher process reads (:meth:`StateLayout.pack` / :meth:`unpack`,
  ``RECORD``): numbers in declaration order, then integers, then the observer gains;
- the published JSON Schema (:meth:`StateLayout.schema`, written to ``wamrt/schemas/state.json``:
  ``python -m wamrt.wire.state`` regenerates it, a test checks it);
- the dashboard's decoding (:meth:`StateLayout.flatten`: every number of a message by a flat name,
  ``f_hat_x``, ``q1``, ``compute_us``).

Adding a field is one line in :class:`Snapshot` (and the daemon filling it; the dashboard plots what its
``COLUMNS`` name). :data:`PUBLISHED` declares the two fields the publisher adds (the loop's rolling p99 and
the count of samples dropped before publication). The encoders are generated code (``exec`` of source built
from the declaration): they run in the loop thread and the publisher for every sample, where a walk over
the declaration would cost several times more.
"""

from __future__ import annotations

import json
import math
import struct
import sys
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, NamedTuple

from wamrt.control.factory import CONTROLLER_NAMES
from wamrt.control.impedance import ImpedanceParams
from wamrt.model.linalg2 import Vec2
from wamrt.wire.modes import MODES, PHASES

MAX_GAINS = 32
"""Observer gain values a shared-memory record holds."""
WORLD = "world x-z"
JOINT = "joint"


@dataclass(frozen=True, slots=True)
class F:
    """What a state field is.

    ``doc``: one line; ``unit``: SI unit (or ``us``); ``frame``: ``world x-z`` (2-vectors [x, z]) or
    ``joint`` ([q1, q2]); ``json``: dotted path in the message (default: the field's name); ``nullable``:
    a non-finite value is part of the contract (published as null); ``enum``: the allowed strings;
    ``minimum``: an integer's lower bound.
    """

    doc: str
    unit: str = ""
    frame: str = ""
    json: str = ""
    nullable: bool = False
    enum: tuple[str, ...] = ()
    minimum: int | None = None


Gains = dict[str, list[float]]
Stuck = tuple[bool, bool]


class Snapshot(NamedTuple):
    """One telemetry sample, taken in the loop (plain values only; formatted by the publishers)."""

    t: Annotated[float, F("daemon CLOCK_MONOTONIC time of the sample", "s")]
    seq: Annotated[int, F("increments by one per sample; a gap means dropped samples", minimum=1)]
    controller: Annotated[str, F("the selected controller", enum=CONTROLLER_NAMES)]
    mode: Annotated[str, F("the daemon's mode", enum=MODES)]
    fault: Annotated[str, F("fault reason, empty when none")]
    t_cycle: Annotated[
        float,
        F(
            "the cycle's time: CLOCK_MONOTONIC of the loop's wake-up (the emulator's sim/cycles stamps the "
            "GET P it answered on the same clock), or cycle x period in lock-step runs",
            "s",
            nullable=True,
        ),
    ]
    phase: Annotated[
        str,
        F(
            "the task's segment: approach and return are joint-space moves, paper the task, stop the "
            "stop after it; none outside an active run or while the reference holds the pose",
            enum=PHASES,
        ),
    ]
    q: Annotated[Vec2, F("measured joint angles (WAM J2, J4)", "rad", JOINT)]
    qd_hat: Annotated[Vec2, F("estimated joint rates", "rad/s", JOINT)]
    tau: Annotated[Vec2, F("commanded joint torques", "N m", JOINT)]
    dtau: Annotated[
        Vec2, F("the compensator's part of tau (the model adds it to its own terms)", "N m", JOINT)
    ]
    x: Annotated[Vec2, F("tool point", "m", WORLD)]
    x_d: Annotated[Vec2, F("reference tool point", "m", WORLD)]
    xd_hat: Annotated[Vec2, F("estimated tool velocity", "m/s", WORLD)]
    f_hat: Annotated[Vec2, F("estimated interaction force on the tool", "N", WORLD)]
    i_e: Annotated[Vec2, F("impedance error I_e from the estimates", "N", WORLD)]
    s: Annotated[Vec2, F("the SMC's sliding variable (zero for other controllers)", "", JOINT)]
    xd_d: Annotated[Vec2, F("reference tool velocity", "m/s", WORLD)]
    xdd_d: Annotated[Vec2, F("reference tool acceleration", "m/s^2", WORLD)]
    stuck: Annotated[
        Stuck,
        F(
            "per joint: the observer found it stuck in friction (its share of f_hat is ambiguous by the "
            "joint's stiction)",
            frame=JOINT,
        ),
    ]
    payload_change_n: Annotated[
        float,
        F(
            "a force estimate along z that persisted where no contact is expected (joint-space moves; "
            "wamrt.rt.payload_watch): a payload changed since the gravity calibration? null: none",
            "N",
            nullable=True,
        ),
    ]
    gains: Annotated[
        Gains,
        F(
            "observer gains by name, one value per joint (the loop sends them every tenth sample)",
            json="observer",
        ),
    ]
    imp_effective: Annotated[
        ImpedanceParams, F("the impedance in effect (ramping to the target)", json="impedance.effective")
    ]
    imp_target: Annotated[ImpedanceParams, F("the impedance requested", json="impedance.target")]
    tank_j: Annotated[float, F("energy tank level (null without a tank)", "J", json="tank", nullable=True)]
    compute_us: Annotated[
        float, F("this sample's cycle compute time", "us", json="loop.compute_us", nullable=True)
    ]
    overruns: Annotated[int, F("missed releases since start", json="loop.overruns", minimum=0)]
    period_error_us: Annotated[
        float, F("this sample's wake-up minus release", "us", json="loop.period_error_us", nullable=True)
    ]
    incomplete_cycles: Annotated[
        int,
        F(
            "cycles with an incomplete position reply since start (the last command was sent again)",
            json="loop.incomplete_cycles",
            minimum=0,
        ),
    ]
    late_cycles: Annotated[
        int,
        F(
            "cycles released late since start (skipped releases, or a wake-up later than a quarter period)",
            json="loop.late_cycles",
            minimum=0,
        ),
    ]
    t_irregular: Annotated[
        float,
        F(
            "t_cycle of the last incomplete or late cycle (null: none yet)",
            "s",
            json="loop.t_irregular",
            nullable=True,
        ),
    ]


PUBLISHED: tuple[tuple[str, type, F], ...] = (
    (
        "period_error_us_p99",
        float,
        F(
            "p99 of wake-up minus release over the last 2 s of cycles",
            "us",
            json="loop.period_error_us_p99",
            nullable=True,
        ),
    ),
    (
        "telemetry_dropped",
        int,
        F("samples dropped before publication since start", json="loop.telemetry_dropped", minimum=0),
    ),
)
"""Fields the publisher adds to every message (arguments of :meth:`StateLayout.encode`)."""


# -- derivation --------------------------------------------------------------------------------------------

KINDS = ("float", "int", "str", "vec2", "bool2", "gains", "impedance")


@dataclass(frozen=True, slots=True)
class Field:
    """One declared field, resolved: its name, kind (``KINDS``), metadata and JSON path."""

    name: str
    kind: str
    meta: F
    path: tuple[str, ...]
    published: bool = False
    """Added by the publisher (``PUBLISHED``), not in the record."""


def _kind(tp: Any, name: str) -> str:
    if tp is float:
        return "float"
    if tp is int:
        return "int"
    if tp is str:
        return "str"
    if tp is ImpedanceParams:
        return "impedance"
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple and args == (float, float):
        return "vec2"
    if origin is tuple and args == (bool, bool):
        return "bool2"
    if origin is dict:
        return "gains"
    raise TypeError(f"state field {name!r}: no encoding for {tp!r}")


def _fields(record: type, published: Iterable[tuple[str, type, F]]) -> tuple[Field, ...]:
    hints = typing.get_type_hints(record, include_extras=True)
    out = []
    for name in record._fields:  # type: ignore[attr-defined]
        hint = hints[name]
        if typing.get_origin(hint) is not Annotated:
            raise TypeError(f"state field {name!r} has no F(...) annotation")
        tp, *extras = typing.get_args(hint)
        meta = next(e for e in extras if isinstance(e, F))
        out.append(Field(name, _kind(tp, name), meta, tuple((meta.json or name).split("."))))
    for name, tp, meta in published:
        out.append(Field(name, _kind(tp, name), meta, tuple((meta.json or name).split(".")), True))
    return tuple(out)


def _tree(fields: Iterable[Field]) -> dict[str, Any]:
    """The message's nesting: name -> Field, or name -> subtree (first appearance order)."""
    root: dict[str, Any] = {}
    for f in fields:
        node = root
        for part in f.path[:-1]:
            node = node.setdefault(part, {})
            if isinstance(node, Field):
                raise TypeError(f"state field {f.name!r}: {part!r} is a field, not an object")
        if f.path[-1] in node:
            raise TypeError(f"state field {f.name!r}: JSON path {'.'.join(f.path)} used twice")
        node[f.path[-1]] = f
    return root


_enc_str = json.encoder.encode_basestring_ascii
_float_repr = float.__repr__


def jnum(v: Any) -> str:
    """A JSON number (``float(v)``), null for NaN or inf."""
    f = float(v)
    return _float_repr(f) if f - f == 0.0 else "null"


def jint(v: Any) -> str:
    return int.__repr__(int(v))


def jbool(v: Any) -> str:
    return "true" if v else "false"


def observer_json(gains: Mapping[str, Iterable[float]]) -> str:
    """The message's ``observer`` object (the publishers format it once per change of the gains)."""
    return "{" + ",".join(f"{_enc_str(str(k))}:[{','.join(map(jnum, v))}]" for k, v in gains.items()) + "}"


_IMP = ("M_d", "B_d", "K_d")


def json_number(v: float) -> float | None:
    """A JSON number, or None (null) for NaN/inf (JSON has neither)."""
    f = float(v)
    return f if math.isfinite(f) else None


class StateLayout:
    """Everything derived from a state declaration (a NamedTuple of ``Annotated[type, F(...)]`` fields)."""

    def __init__(self, record: type, published: Iterable[tuple[str, type, F]] = PUBLISHED) -> None:
        self.record = record
        self.fields = _fields(record, published)
        self.tree = _tree(self.fields)
        self.published = tuple(f for f in self.fields if f.published)
        self.in_record = tuple(f for f in self.fields if not f.published)
        self._build_encoder()
        self._build_record()

    # -- JSON ------------------------------------------------------------------------------------------

    def message(self, snap: Any, gains: Mapping[str, Iterable[float]], **published: Any) -> dict[str, Any]:
        """The message as a dict (non-finite numbers as None); ``gains``: the latest observer gains;
        ``published``: the :data:`PUBLISHED` values by name (missing ones are None)."""

        def value(f: Field) -> Any:
            v: Any = published.get(f.name) if f.published else getattr(snap, f.name)
            if f.kind == "float":
                return None if v is None else json_number(v)
            if f.kind == "int":
                return None if v is None else int(v)
            if f.kind == "str":
                return str(v)
            if f.kind == "vec2":
                return [json_number(v[0]), json_number(v[1])]
            if f.kind == "bool2":
                return [bool(v[0]), bool(v[1])]
            if f.kind == "gains":
                return {str(k): [json_number(a) for a in vals] for k, vals in gains.items()}
            m = {k: getattr(v, k) for k in _IMP}
            return {
                k: [[json_number(a[0]), json_number(a[1])], [json_number(a[2]), json_number(a[3])]]
                for k, a in m.items()
            }

        def build(node: dict[str, Any]) -> dict[str, Any]:
            return {k: value(v) if isinstance(v, Field) else build(v) for k, v in node.items()}

        return build(self.tree)

    def _build_encoder(self) -> None:
        args: list[str] = []

        def expr(f: Field) -> tuple[str, list[str]]:
            src = f.name if f.published else f"s.{f.name}"
            if f.kind == "float":
                return "%s", [f"pnum({src})" if f.published else f"jnum({src})"]
            if f.kind == "int":
                return "%s", [f"jint({src})"]
            if f.kind == "str":
                return "%s", [f"enc({src})"]
            if f.kind == "vec2":
                return "[%s,%s]", [f"jnum({src}[0])", f"jnum({src}[1])"]
            if f.kind == "bool2":
                return "[%s,%s]", [f"jbool({src}[0])", f"jbool({src}[1])"]
            if f.kind == "gains":
                return "%s", ["observer"]
            fmt = ",".join(f'"{k}":[[%s,%s],[%s,%s]]' for k in _IMP)
            return "{" + fmt + "}", [f"jnum({src}.{k}[{i}])" for k in _IMP for i in range(4)]

        def walk(node: dict[str, Any]) -> str:
            items = []
            for k, v in node.items():
                if isinstance(v, Field):
                    fmt, a = expr(v)
                    args.extend(a)
                    items.append(f'"{k}":{fmt}')
                else:
                    items.append(f'"{k}":{walk(v)}')
            return "{" + ",".join(items) + "}"

        template = walk(self.tree)
        names = ", ".join(f.name for f in self.published)
        src = f"def encode(s, observer, {names}):\n    return (TEMPLATE % ({', '.join(args)},)).encode()\n"
        ns: dict[str, Any] = {
            "TEMPLATE": template.replace("%", "%%").replace("%%s", "%s"),
            "jnum": jnum,
            "jint": jint,
            "jbool": jbool,
            "enc": _enc_str,
            "pnum": lambda v: "null" if v is None else jnum(v),
        }
        exec(compile(src, f"<state encoder of {self.record.__name__}>", "exec"), ns)
        self.template = ns["TEMPLATE"]
        self._encode: Callable[..., bytes] = ns["encode"]

    def encode(self, snap: Any, observer: str, *published: Any) -> bytes:
        """The message's bytes: ``observer`` from :func:`observer_json`, then the :data:`PUBLISHED` values
        in their order (a float may be None: null). Equal to ``payloads.dumps(message(...))``."""
        return self._encode(snap, observer, *published)

    # -- the shared-memory record ------------------------------------------------------------------------

    def _build_record(self) -> None:
        nums: list[str] = []  # expressions packed as float64, in order
        ints: list[str] = []  # as int64
        self.text_fields = tuple(f.name for f in self.in_record if f.kind == "str")
        for f in self.in_record:
            a = f"s.{f.name}"
            if f.kind == "float":
                nums.append(a)
            elif f.kind == "vec2":
                nums += [f"{a}[0]", f"{a}[1]"]
            elif f.kind == "impedance":
                nums += [f"{a}.{k}[{i}]" for k in _IMP for i in range(4)]
            elif f.kind == "int":
                ints.append(a)
            elif f.kind == "bool2":
                ints.append(f"((1 if {a}[0] else 0) | (2 if {a}[1] else 0))")
        self.n_numbers = len(nums)
        self.n_ints = len(ints)
        # body: numbers | ints | text version, gain count | gains | seq_end
        self.body = struct.Struct(f"<{len(nums)}d{len(ints)}q qq {MAX_GAINS}d q")
        self.record_struct = struct.Struct("<q" + self.body.format[1:])
        text = ", ".join(f"s.{n}" for n in self.text_fields)
        pack_src = (
            "def pack(buf, off, s, version, g):\n"
            f"    BODY_PACK(buf, off, {', '.join(nums + ints)}, version, len(g), *g, *ZEROS[len(g):],"
            " s.seq)\n"
            "def text_key(s, n):\n"
            f"    return ({text}, n)\n"
        )
        # unpack: keyword arguments of the record, from the body and the text
        kw: list[str] = []
        i_num, i_int = 0, self.n_numbers
        i_text = 0
        for f in self.in_record:
            if f.kind == "float":
                kw.append(f"{f.name}=b[{i_num}]")
                i_num += 1
            elif f.kind == "vec2":
                kw.append(f"{f.name}=(b[{i_num}], b[{i_num + 1}])")
                i_num += 2
            elif f.kind == "impedance":
                mats = ["(" + ", ".join(f"b[{i_num + 4 * j + c}]" for c in range(4)) + ")" for j in range(3)]
                kw.append(f"{f.name}=IMP({', '.join(mats)})")
                i_num += 12
            elif f.kind == "int":
                kw.append(f"{f.name}=b[{i_int}]")
                i_int += 1
            elif f.kind == "bool2":
                kw.append(f"{f.name}=(bool(b[{i_int}] & 1), bool(b[{i_int}] & 2))")
                i_int += 1
            elif f.kind == "str":
                kw.append(f"{f.name}=text[{i_text}]")
                i_text += 1
            elif f.kind == "gains":
                kw.append(f"{f.name}=gains")
        self._gains_at = i_int + 2  # after the text version and the gain count
        unpack_src = f"def unpack(b, text, gains):\n    return RECORD({', '.join(kw)})\n"
        ns: dict[str, Any] = {
            "BODY_PACK": self.body.pack_into,
            "ZEROS": (0.0,) * MAX_GAINS,
            "RECORD": self.record,
            "IMP": ImpedanceParams,
        }
        exec(compile(pack_src + unpack_src, f"<state record of {self.record.__name__}>", "exec"), ns)
        self._pack: Callable[..., None] = ns["pack"]
        self.text_key: Callable[[Any, int], tuple[Any, ...]] = ns["text_key"]
        """``text_key(snap, n)``: the string fields, then ``n`` (a writer's gain layout length)."""
        self.pack_into: Callable[..., None] = ns["pack"]
        """:meth:`pack` itself (no wrapper call: the loop thread writes a record per sample)."""
        self._unpack: Callable[..., Any] = ns["unpack"]

    def pack(self, buf: Any, off: int, snap: Any, text_version: int, gains: tuple[float, ...]) -> None:
        """Write ``snap``'s body at ``off`` (after its leading seq): numbers, integers, the text version,
        the gains (at most ``MAX_GAINS`` values) and the trailing seq."""
        self._pack(buf, off, snap, text_version, gains)

    def unpack(self, body: tuple[Any, ...], text: tuple[str, ...], layout: list[list[Any]]) -> Any:
        """The record from a body and its text (the string fields in order); ``layout``: the gains'
        [name, count] pairs."""
        n = int(body[self._gains_at - 1])
        vals = body[self._gains_at : self._gains_at + n]
        gains: dict[str, list[float]] = {}
        i = 0
        for name, k in layout:
            gains[name] = list(vals[i : i + k])
            i += k
        return self._unpack(body, text, gains)

    def text_version(self, body: tuple[Any, ...]) -> int:
        return int(body[self._gains_at - 2])

    # -- schema and decoding -----------------------------------------------------------------------------

    def schema(self) -> dict[str, Any]:
        """The message's JSON Schema (draft 2020-12)."""

        def prop(f: Field) -> dict[str, Any]:
            m = f.meta
            unit = f", {m.unit}" if m.unit else ""
            frame = f" ({'[x, z]' if m.frame == WORLD else '[q1, q2]'})" if m.frame else ""
            p: dict[str, Any]
            if f.kind == "float":
                p = {"type": ["number", "null"] if m.nullable else "number"}
            elif f.kind == "int":
                p = {"type": "integer"}
                if m.minimum is not None:
                    p["minimum"] = m.minimum
            elif f.kind == "str":
                p = {"enum": list(m.enum)} if m.enum else {"type": "string"}
            elif f.kind == "vec2":
                p = {"$ref": "#/$defs/vec2"}
            elif f.kind == "bool2":
                p = {"type": "array", "items": {"type": "boolean"}, "minItems": 2, "maxItems": 2}
            elif f.kind == "gains":
                p = {"type": "object", "additionalProperties": {"$ref": "#/$defs/numbers"}}
            else:
                p = {"$ref": "#/$defs/impedance"}
            p["description"] = f"{m.doc}{frame}{unit}"
            return p

        def obj(node: dict[str, Any]) -> dict[str, Any]:
            return {
                "type": "object",
                "additionalProperties": False,
                "required": list(node),
                "properties": {k: prop(v) if isinstance(v, Field) else obj(v) for k, v in node.items()},
            }

        number = {"type": ["number", "null"]}
        pair = {"type": "array", "items": number, "minItems": 2, "maxItems": 2}
        mat2 = {"type": "array", "items": {"$ref": "#/$defs/vec2"}, "minItems": 2, "maxItems": 2}
        imp = {
            "type": "object",
            "additionalProperties": False,
            "required": list(_IMP),
            "properties": {k: {"$ref": "#/$defs/mat2"} for k in _IMP},
            "description": "kg, N s/m, N/m; 2x2 row-major over world x-z",
        }
        return {
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "$id": "https://wamrt.invalid/schemas/state.json",
            "title": "wam/<arm>/state",
            "description": "Daemon telemetry, one message per sample at [telemetry] rate_hz, derived from "
            "wamrt.wire.state.Snapshot. 2-vectors are [x, z] (world) or [q1, q2] (joints); non-finite "
            "numbers are null.",
            **obj(self.tree),
            "$defs": {
                "vec2": pair,
                "numbers": {"type": "array", "items": number},
                "mat2": mat2,
                "impedance": imp,
            },
        }

    def flat_names(self) -> tuple[str, ...]:
        """The names :meth:`flatten` gives: a number's JSON key; a 2-vector's key + ``_x``/``_z`` (world)
        or ``1``/``2`` (joint)."""
        out: list[str] = []
        for f in self.fields:
            key = f.path[-1]
            if f.kind in ("float", "int"):
                out.append(key)
            elif f.kind == "vec2":
                out += [key + s for s in (("_x", "_z") if f.meta.frame == WORLD else ("1", "2"))]
        return tuple(out)

    def flatten(self, msg: Mapping[str, Any]) -> dict[str, float]:
        """Every number of a message by its flat name (NaN where missing or not a number)."""
        out: dict[str, float] = {}
        for f in self.fields:
            v: Any = msg
            for part in f.path:
                v = v.get(part) if isinstance(v, Mapping) else None
            key = f.path[-1]
            if f.kind in ("float", "int"):
                out[key] = _as_float(v)
            elif f.kind == "vec2":
                a, b = (v[0], v[1]) if isinstance(v, list | tuple) and len(v) >= 2 else (None, None)
                names = (key + "_x", key + "_z") if f.meta.frame == WORLD else (key + "1", key + "2")
                out[names[0]], out[names[1]] = _as_float(a), _as_float(b)
        return out


def _as_float(v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return math.nan
    return float(v)


LAYOUT = StateLayout(Snapshot)
"""The state's derived forms."""


def write_schema(path: str) -> None:
    """Write :meth:`StateLayout.schema` of :data:`LAYOUT` to ``path`` (the published state.json)."""
    with open(path, "w") as f:
        f.write(json.dumps(LAYOUT.schema(), indent=2) + "\n")


SCHEMA_PATH = Path(__file__).resolve().parents[1] / "schemas" / "state.json"
"""Where the published schema lives in the package (``wamrt/schemas/state.json``)."""


if __name__ == "__main__":
    write_schema(sys.argv[1] if len(sys.argv) > 1 else str(SCHEMA_PATH))
