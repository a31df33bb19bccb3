"""A plain (not editable) install works: the wheel holds every file the processes read beside their modules,
and from outside the checkout the installed package loads its shipped model and compensator, answers
``wamrt --version`` and runs ``wamrt daemon`` against ``wamrt emulator`` up to an active arm.

The slow test builds the wheel offline (``pip wheel --no-deps --no-build-isolation --no-index`` from a copy
of the sources) and installs it alone (``--no-deps``) into a fresh venv without pip whose dependencies
come from this environment's site-packages through a ``.pth`` file: no download, a few seconds.
"""

from __future__ import annotations

import fnmatch
import os
import shutil
import subprocess
import sys
import sysconfig
import tomllib
import zipfile
from importlib.metadata import version
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("wamrt", "sim_backend", "dashboard")
BUILT = ("__pycache__", "*.pyc", "*.so", "*.c", "*.egg-info", "build")
"""What a build or a test run leaves beside the sources (never shipped)."""
PIP = (sys.executable, "-m", "pip")


def data_files() -> list[str]:
    """The files under the packages that are not Python sources or build products, relative to ROOT."""
    out = []
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*")):
            rel = f.relative_to(ROOT)
            if (
                f.is_dir()
                or f.suffix == ".py"
                or any(fnmatch.fnmatch(p, b) for p in rel.parts for b in BUILT)
            ):
                continue
            out.append(rel.as_posix())
    return out


def test_every_data_file_beside_the_modules_is_package_data() -> None:
    """A JSON, TOML or URDF file a module reads by a path relative to itself must be in the wheel: each
    matches a ``[tool.setuptools.package-data]`` pattern of its package."""
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    files = data_files()
    assert "wamrt/compensator/data/compensator.json" in files and "sim_backend/urdf/planar_wam.urdf" in files
    missing = []
    for rel in files:
        pkg, inside = rel.split("/", 1)
        if not any(fnmatch.fnmatch(inside, p) for p in patterns.get(pkg, [])):
            missing.append(rel)
    assert not missing, f"not in package-data (pyproject.toml): {missing}"


def build_wheel(dest: Path) -> Path:
    """The wheel of a copy of the sources (the checkout gets no build/ or egg-info)."""
    src = dest / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns(*BUILT))
    subprocess.run(
        [*PIP, "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index", "-w", str(dest), str(src)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    (wheel,) = dest.glob("wamrt-*.whl")
    return wheel


def install_alone(wheel: Path, venv: Path) -> Path:
    """A venv holding only the wheel's packages, this environment's site-packages after its own on
    sys.path for the dependencies; its python."""
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    subprocess.run(
        [*PIP, "--python", str(python), "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
        capture_output=True,
        timeout=300,
    )
    # Written after the install: pip would otherwise see (and offer to replace) the checkout's editable wamrt.
    site = subprocess.run(
        [str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    (Path(site) / "project-deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python


CHECK = """
import json, sys
import wamrt, sim_backend, dashboard
from wamrt.compensator.artifacts import DEFAULT_IDENTIFIED_PATH, DEFAULT_NETWORK_PATH
from wamrt.rt.service import load_compensator, nominal_model
from sim_backend.urdf import URDF_PATH
from wamrt.api.schemas import load_schema
from wamrt.config import load_scenario
from pathlib import Path
model = nominal_model("identified")
comp = load_compensator("default")
scenario = load_scenario(Path(wamrt.__file__).parent / "scenarios" / "stiff_surface.toml")
print(json.dumps({
    "modules": [m.__file__ for m in (wamrt, sim_backend, dashboard)],
    "data": [str(DEFAULT_IDENTIFIED_PATH), str(DEFAULT_NETWORK_PATH), str(URDF_PATH)],
    "model": type(model).__name__, "compensator": type(comp).__name__,
    "schema": load_schema("state")["type"], "scenario": scenario.name,
}))
"""


@pytest.mark.slow
@pytest.mark.process
def test_the_installed_wheel_runs_from_outside_the_checkout(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import json

    from wamrt.api.client import Client
    from wamrt.bench.system import LocalSystem, ensure_active

    wheel = build_wheel(tmp_path)
    names = set(zipfile.ZipFile(wheel).namelist())
    assert set(data_files()) <= names, sorted(set(data_files()) - names)
    assert not [n for n in names if n.endswith(".so")], (
        "the wheel is pure Python (make native compiles in place)"
    )

    venv = tmp_path / "venv"
    python = install_alone(wheel, venv)
    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("PYTHONPATH", raising=False)
    env = dict(os.environ)

    r = subprocess.run([str(python), "-c", CHECK], capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    site = str(venv)
    assert all(p.startswith(site) for p in found["modules"] + found["data"]), found
    assert (found["model"], found["compensator"]) == ("PlanarWamModel", "NeuralCompensator")
    assert (found["schema"], found["scenario"]) == ("object", "stiff-surface")

    wamrt = venv / "bin" / "wamrt"
    r = subprocess.run([str(wamrt), "--version"], capture_output=True, text=True, env=env, timeout=60)
    assert r.returncode == 0 and r.stdout.strip() == f"wamrt {version('wamrt')}", (r.stdout, r.stderr)

    system = LocalSystem(tmp_path / "system", loop_rate_hz=250.0, controller="gravity", command=(str(wamrt),))
    r = subprocess.run(
        [str(wamrt), "config", "--check", str(system.config_path)], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0, r.stderr
    system.start()
    try:
        with Client(system.cfg) as client:
            system.wait_ready(client, timeout=90.0)
            status = ensure_active(client, timeout=60.0)
        assert status["mode"] == "active" and status["controller"] == "gravity", status
    finally:
        system.close()


def test_the_readme_names_what_make_test_installs_as_root() -> None:
    makefile = (ROOT / "Makefile").read_text().splitlines()
    (line,) = [ln for ln in makefile if ln.startswith("SYSTEM_PACKAGES :=")]
    packages = line.split(":=", 1)[1].split()
    readme = (ROOT / "README.md").read_text()
    assert f"| `make test` as root | `{' '.join(packages)}` |" in readme
