"""The compiled hot path (wamrt.native): used only when complete and current, identical to the sources."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from wamrt import native

REPO = Path(__file__).resolve().parents[2]


def _layout(root: Path, modules: tuple[str, ...], compiled: tuple[str, ...], shared: bool) -> None:
    for m in modules:
        src = native.source_path(m, root)
        src.parent.mkdir(parents=True, exist_ok=True)
        src.write_text("X = 1\n")
    time.sleep(0.01)
    for m in compiled:
        native.extension_path(m, root).write_bytes(b"not a real extension")
    if shared:
        native.extension_path("pkg.g__mypyc", root).write_bytes(b"")


def test_a_build_is_used_only_when_complete_and_newer_than_every_source(tmp_path: Path) -> None:
    mods = ("pkg.a", "pkg.sub.b")
    _layout(tmp_path, mods, compiled=(), shared=False)
    assert native.stale_reason(mods, "pkg.g", tmp_path) == "not built"
    _layout(tmp_path, mods, compiled=("pkg.a",), shared=True)
    assert native.stale_reason(mods, "pkg.g", tmp_path) == "pkg.sub.b not compiled"
    native.extension_path("pkg.sub.b", tmp_path).write_bytes(b"")
    assert native.stale_reason(mods, "pkg.g", tmp_path) is None
    # An edit after the build (mtime newer than the extension) makes the whole group stale.
    src = native.source_path("pkg.sub.b", tmp_path)
    later = native.extension_path("pkg.sub.b", tmp_path).stat().st_mtime + 5.0
    os.utime(src, (later, later))
    assert native.stale_reason(mods, "pkg.g", tmp_path) == "pkg/sub/b.py changed since the build"


def _run(code: str, **env: str) -> dict[str, object]:
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])  # type: ignore[no-any-return]


_FILES = """
import json, sys, wamrt.rt.daemon, wamrt.protocol.host_driver
from wamrt import native
print(json.dumps({"status": native.status(),
                  "files": [sys.modules[m].__file__ for m in native.MODULES if m in sys.modules]}))
"""


def test_wamrt_pure_imports_every_module_of_the_group_from_its_source() -> None:
    r = _run(_FILES, WAMRT_PURE="1")
    status = r["status"]
    assert isinstance(status, dict) and status["compiled"] is False and "WAMRT_PURE" in status["reason"]
    files = r["files"]
    assert isinstance(files, list) and len(files) >= 5
    assert all(str(f).endswith(".py") for f in files)


# One deterministic closed loop of the hot path: the nominal model as the plant, driven through the
# observer, the compensator and the SMC impedance controller; every float of the outputs is printed.
_LOOP = """
import json
from wamrt.config import load_config
from wamrt.model.dynamics import forward_dynamics
from wamrt.model.kinematics import jacobian
from wamrt.protocol.host_driver import JointReading, LinkState
from wamrt.protocol.properties import SafetyMode
from wamrt.rt.build import build_cycle
from wamrt.rt.service import load_compensator, nominal_model
from wamrt import native


class Plant:
    # The nominal model integrated with explicit Euler, positions on a 5e-6 rad grid; pushed from cycle 200.
    vl2_m_s = 1.0

    def __init__(self, model):
        self.model, self.q, self.qd, self.tau, self.k = model, (0.3, 1.2), (0.0, 0.0), (0.0, 0.0), 0

    def read(self):
        self.k += 1
        q = self.q
        return JointReading(self.k, 0.0, (0.0, q[0], 0.0, q[1]), (0, 0, 0, 0), 0xF, 4, LinkState.OK, 0,
                            SafetyMode.ACTIVE, None, False, 0.0, ())

    def send_torques(self, tau):
        self.tau = tau

    def set_idle(self):
        pass

    def advance(self, dt):
        q, qd, m = self.q, self.qd, self.model
        f = (0.0, -5.0) if self.k > 200 else (0.0, 0.0)
        J = jacobian(m, q)
        tau_ext = (J[0] * f[0] + J[2] * f[1], J[1] * f[0] + J[3] * f[1])
        qdd = forward_dynamics(m, q, qd, self.tau, True, tau_ext)
        self.qd = (qd[0] + dt * qdd[0], qd[1] + dt * qdd[1])
        self.q = (round((q[0] + dt * self.qd[0]) * 2e5) / 2e5, round((q[1] + dt * self.qd[1]) * 2e5) / 2e5)


cfg = load_config(None)
model = nominal_model(cfg.daemon.model)
plant = Plant(model)
cycle = build_cycle(cfg, model, plant, load_compensator("default"))
cycle.supervisor.connected()
out = []
dt = 0.002
for k in range(400):
    cycle.step((k + 1) * dt)
    est = cycle.est
    out.append([*cycle.tau, *est.qd_hat, *est.f_ext_hat, *cycle.manager.dtau])
    plant.advance(dt)
print(json.dumps({"compiled": native.status()["compiled"], "out": out}))
"""


def test_the_compiled_hot_path_computes_what_the_sources_compute() -> None:
    if native.stale_reason() is not None:
        if os.environ.get("WAMRT_REQUIRE_NATIVE") == "1":
            pytest.fail(f"the compiled hot path is not usable ({native.stale_reason()}); run `make native`")
        pytest.skip(f"no current compiled build ({native.stale_reason()})")
    compiled = _run(_LOOP)
    pure = _run(_LOOP, WAMRT_PURE="1")
    assert compiled["compiled"] is True and pure["compiled"] is False
    a, b = compiled["out"], pure["out"]
    assert isinstance(a, list) and isinstance(b, list) and len(a) == len(b) == 400
    pairs = [(x, y) for ra, rb in zip(a, b, strict=True) for x, y in zip(ra, rb, strict=True)]
    worst = max(abs(x - y) / (1.0 + abs(y)) for x, y in pairs)
    assert worst < 1e-9, worst
    # The loop did something: the pushed arm moved the force estimate.
    assert abs(a[-1][5]) > 1.0


@pytest.mark.slow
def test_the_loop_modules_unit_tests_pass_interpreted() -> None:
    """The sources run as they are, too (no C compiler, WAMRT_PURE, or an edit since the build)."""
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "tests/estimation/test_differentiators.py",
            "tests/estimation/test_hosm_observer.py",
            "tests/control/test_controllers.py",
            "tests/protocol/test_codec.py",
            "tests/protocol/test_lockstep.py",
        ],
        cwd=REPO,
        env={**os.environ, "WAMRT_PURE": "1", "WAMRT_REQUIRE_NATIVE": "0"},
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]


def test_settings_types_live_in_interpreted_modules_and_keep_their_declared_types() -> None:
    """mypyc strips the annotations of the classes it compiles (``tuple[float, float]`` becomes ``type``),
    which msgspec reads: every settings type lives in a module the build leaves interpreted, so TOML lists
    still become the declared tuples (and are checked) whether the hot path runs compiled or not."""
    import msgspec

    import wamrt.config as config
    from wamrt.control.factory import CONTROLLERS, ControllerTables
    from wamrt.estimation.factory import OBSERVER_SETTINGS
    from wamrt.estimation.settings import AdaptationSettings, HosmSettings
    from wamrt.settings import ConfigError, load
    from wamrt.trajectory_settings import TrajectorySettings

    types = [
        *(e.settings for e in CONTROLLERS.values()),
        *OBSERVER_SETTINGS.values(),
        AdaptationSettings,
        ControllerTables,
        TrajectorySettings,
        *(v for v in vars(config).values() if isinstance(v, type) and issubclass(v, msgspec.Struct)),
    ]
    assert len(types) > 15
    for t in types:
        assert t.__module__ not in native.MODULES, t
    s = load({"L": [40, 400], "adaptation": {"dead_zone": [1e-4, 2e-4]}}, HosmSettings, "observer")
    assert s.L == (40.0, 400.0) and s.adaptation.dead_zone == (1e-4, 2e-4)
    with pytest.raises(ConfigError, match=r"observer\.L: expected 2 values, got 1"):
        load({"L": [1.0]}, HosmSettings, "observer")
