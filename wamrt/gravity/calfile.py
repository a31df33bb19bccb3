"""The gravity calibration file (JSON, written by ``wamrt calibrate``, read at start-up through
``[daemon] gravity_calibration``) and the model it makes.

Format (``FORMAT``, version 1); units N m and rad, joints [q1, q2] = [WAM J2, WAM J4]::

    {
      "format": "wamrt-gravity-calibration", "version": 1,
      "arm": "wam0", "date": "2025-01-01T12:00:00+00:00", "mode": "lockstep" | "live",
      "model": "identified",              # the nominal model the arm was held with
      "moments": {"w1": [u, v], "w2": [u, v]},   # N m, each link's frame (wamrt.gravity.fit)
      "poses": [{"target": [q1, q2], "q": [q1, q2], "tau": [t1, t2],
                 "sides": [[t1, t2], [t1, t2]], "residual": [r1, r2]}, ...],
      "residual_rms": [r1, r2],
      "settings": {...}                    # the procedure's (approach, speeds, hold and settle times)
    }

Only ``format``, ``version`` and ``moments`` are used; the rest documents the run. Every key is checked:
an unknown key, a missing one or a value of the wrong shape is a ``ConfigError`` naming the file and key,
and nothing is applied.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from wamrt.config import ConfigError
from wamrt.gravity.fit import FirstMoments
from wamrt.model.linalg2 import Vec2
from wamrt.model.model import PlanarWamModel

FORMAT = "wamrt-gravity-calibration"
VERSION = 1
_KEYS = ("format", "version", "arm", "date", "mode", "model", "moments", "poses", "residual_rms", "settings")


@dataclass(frozen=True, slots=True)
class PoseRecord:
    """One held pose: its target, the mean measured pose (rad), the mean holding torque of both sides and
    each side's (N m), the fit's residual there (N m)."""

    target: Vec2
    q: Vec2
    tau: Vec2
    sides: tuple[Vec2, Vec2]
    residual: Vec2 = (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class GravityCalibration:
    """What a calibration file holds (module docstring)."""

    moments: FirstMoments
    arm: str = ""
    date: str = ""
    mode: str = ""
    model: str = ""
    poses: tuple[PoseRecord, ...] = ()
    residual_rms: Vec2 = (0.0, 0.0)
    settings: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "arm": self.arm,
            "date": self.date,
            "mode": self.mode,
            "model": self.model,
            "moments": {"w1": list(self.moments.w1), "w2": list(self.moments.w2)},
            "poses": [
                {
                    "target": list(p.target),
                    "q": list(p.q),
                    "tau": list(p.tau),
                    "sides": [list(s) for s in p.sides],
                    "residual": list(p.residual),
                }
                for p in self.poses
            ],
            "residual_rms": list(self.residual_rms),
            "settings": self.settings,
        }

    def write(self, path: str | Path) -> None:
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(self.to_json(), indent=2) + "\n")


def _vec2(value: Any, key: str) -> Vec2:
    ok = (
        isinstance(value, list)
        and len(value) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    )
    if not ok:
        raise ConfigError(f"{key}: expected two finite numbers [u, v] (N m), got {value!r}")
    return (float(value[0]), float(value[1]))


def calibration_from_json(data: Any) -> GravityCalibration:
    """The calibration in a parsed file; ConfigError naming the key (no file name: see ``load``)."""
    if not isinstance(data, dict):
        raise ConfigError(f"expected a JSON object, got {type(data).__name__}")
    unknown = [k for k in data if k not in _KEYS]
    if unknown:
        raise ConfigError(f"unknown key {unknown[0]!r} (known: {', '.join(_KEYS)})")
    if data.get("format") != FORMAT:
        raise ConfigError(f"format: expected {FORMAT!r}, got {data.get('format')!r}")
    if data.get("version") != VERSION:
        raise ConfigError(f"version: expected {VERSION}, got {data.get('version')!r}")
    moments = data.get("moments")
    if not isinstance(moments, dict) or set(moments) != {"w1", "w2"}:
        raise ConfigError(f"moments: expected an object with exactly w1 and w2, got {moments!r}")
    m = FirstMoments(_vec2(moments["w1"], "moments.w1"), _vec2(moments["w2"], "moments.w2"))
    for key in ("arm", "date", "mode", "model"):
        if not isinstance(data.get(key, ""), str):
            raise ConfigError(f"{key}: expected a string, got {data[key]!r}")
    poses = data.get("poses", [])
    if not isinstance(poses, list):
        raise ConfigError(f"poses: expected a list, got {poses!r}")
    records = []
    for i, p in enumerate(poses):
        if not isinstance(p, dict) or set(p) != {"target", "q", "tau", "sides", "residual"}:
            raise ConfigError(f"poses[{i}]: expected target, q, tau, sides and residual, got {p!r}")
        sides = p["sides"]
        if not isinstance(sides, list) or len(sides) != 2:
            raise ConfigError(f"poses[{i}].sides: expected two torques, got {sides!r}")
        records.append(
            PoseRecord(
                _vec2(p["target"], f"poses[{i}].target"),
                _vec2(p["q"], f"poses[{i}].q"),
                _vec2(p["tau"], f"poses[{i}].tau"),
                (_vec2(sides[0], f"poses[{i}].sides[0]"), _vec2(sides[1], f"poses[{i}].sides[1]")),
                _vec2(p["residual"], f"poses[{i}].residual"),
            )
        )
    settings = data.get("settings", {})
    if not isinstance(settings, dict):
        raise ConfigError(f"settings: expected an object, got {settings!r}")
    rms = _vec2(data["residual_rms"], "residual_rms") if "residual_rms" in data else (0.0, 0.0)
    return GravityCalibration(
        m,
        data.get("arm", ""),
        data.get("date", ""),
        data.get("mode", ""),
        data.get("model", ""),
        tuple(records),
        rms,
        settings,
    )


def load_calibration(path: str | Path) -> GravityCalibration:
    """The calibration in ``path``; ConfigError ``daemon.gravity_calibration: <path>: <problem>``."""
    where = f"daemon.gravity_calibration: {path}"
    try:
        text = Path(path).expanduser().read_text()
    except OSError as e:
        raise ConfigError(f"{where}: cannot read: {e.strerror or e}") from None
    try:
        data = json.loads(text)
    except ValueError as e:
        raise ConfigError(f"{where}: not JSON: {e}") from None
    try:
        return calibration_from_json(data)
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None


def calibrated_model(model: PlanarWamModel, moments: FirstMoments) -> PlanarWamModel:
    """``model`` with its gravity replaced by the first moments' (kinematics, inertia and friction kept):
    G1's two terms become one (g1a, beta1; g1b = 0), G2's is (g2, beta2). The parameter set's name says
    so (``<name>+gravcal``)."""
    w1, w2 = moments.w1, moments.w2
    return replace(
        model,
        params=model.params.with_(name=f"{model.params.name}+gravcal"),
        g1a=math.hypot(w1[0], w1[1]),
        beta1=math.atan2(w1[0], w1[1]),
        g1b=0.0,
        g2=math.hypot(w2[0], w2[1]),
        beta2=math.atan2(w2[0], w2[1]),
    )
