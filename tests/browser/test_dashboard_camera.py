"""The arm in view: in headless Chromium at the common window sizes, the dashboard's 3D view shows the
arm, the surface and the tool's path left of the control panel.

The dashboard runs in this process against the fake daemon and emulator (``tests/dashboard``), so that
the test can add markers to its scene. Two checks, each covering the other's blind spot:

- Rendering: magenta markers at the corners of what is framed (the surface hidden, so that none is
  tinted behind it) must show in a screenshot, and every magenta pixel must lie in the canvas left of the
  control panel's DOM box. A screenshot includes the panels, so a marker they cover is missing.
- Projection: the camera the browser reports (``client.camera``: pose, field of view, canvas aspect)
  projects the arm at every instant of the paper's motion into that same area. It is trusted because it
  projects each marker onto its blob in the screenshot (within a few pixels).

Colour detection alone cannot find the arm (its grey links look like the grid and the panels); the
projection alone would miss a camera the browser does not render as reported.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytestmark = [pytest.mark.browser, pytest.mark.timeout(300)]

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dashboard"))

from arm_motion import FACE_X, arm_points  # noqa: E402
from fake_system import FakeSystem, free_port  # noqa: E402

from dashboard.camera import CameraPose, project, subject_points  # noqa: E402

WINDOWS = ((1400, 900), (1920, 1080), (1280, 720))
MARKER_RADIUS_M = 0.015
MARKER_PX = 10
"""How far (CSS px) a marker's blob may lie from its projected centre."""


def _skip_reason() -> str | None:
    import importlib.util

    from wamrt.bench.dashboard import CHROMIUM

    if not Path(CHROMIUM).exists():
        import shutil

        if shutil.which("chromium") is None:
            return "Debian chromium is not installed (/usr/bin/chromium)"
    if importlib.util.find_spec("playwright") is None:
        return "playwright (Python) is not installed"
    return None


def marker_points() -> np.ndarray:
    """The framed box's corners in the arm's plane (y = 0), m: four markers well apart on screen."""
    box = subject_points(FACE_X)
    (x0, _, z0), (x1, _, z1) = box.min(axis=0), box.max(axis=0)
    return np.array([(x, 0.0, z) for x in (x0, x1) for z in (z0, z1)])


@pytest.fixture(scope="module")
def dashboard() -> Iterator[Any]:
    reason = _skip_reason()
    if reason is not None:
        pytest.skip(reason)
    from dashboard.app import Dashboard
    from wamrt.config import ProcessConfig
    from wamrt.settings import replace

    fake = FakeSystem(free_port(), "secret-token")
    cfg = ProcessConfig()
    cfg = replace(cfg, zenoh=replace(cfg.zenoh, listen=(), connect=(fake.endpoint,)))
    d = Dashboard(cfg, port=free_port(), token="secret-token")
    d.surface.visible = False
    for i, p in enumerate(marker_points()):
        d.server.scene.add_icosphere(
            f"/test/marker{i}", radius=MARKER_RADIUS_M, color=(255, 0, 255), position=tuple(p)
        )
    d.start()
    try:
        yield d
    finally:
        d.stop()
        fake.close()


@pytest.fixture(scope="module")
def chromium(dashboard: Any) -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    from wamrt.bench.dashboard import CHROMIUM_ARGS, chromium_executable

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=chromium_executable(), args=CHROMIUM_ARGS)
        yield b
        b.close()


_LAYOUT_JS = """() => {
  const canvas = [...document.querySelectorAll('canvas')]
    .map(c => c.getBoundingClientRect())
    .sort((a, b) => b.width * b.height - a.width * a.height)[0];
  const btn = [...document.querySelectorAll('button')].find(b => b.innerText.includes('Apply impedance'));
  let panel = btn;
  while (panel.parentElement && panel.parentElement.getBoundingClientRect().width < 0.6 * innerWidth)
    panel = panel.parentElement;
  const r = panel.getBoundingClientRect();
  return {canvas: [canvas.x, canvas.y, canvas.width, canvas.height], panel: [r.x, r.y, r.width, r.height]};
}"""
"""The 3D canvas (the largest canvas) and the control panel (the widest ancestor of a control that is
narrower than 60 % of the window) as [x, y, width, height], CSS px."""


def _framed_camera(dashboard: Any, client_ids: set[int], timeout: float = 60.0) -> Any:
    """The new client's camera once it reports the pose it was framed with."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        for cid, client in dashboard.server.get_clients().items():
            pose = dashboard.framing.framed_pose(cid)
            if cid in client_ids or pose is None:
                continue
            cam = client.camera
            if np.allclose(cam.position, pose.position, atol=1e-3) and np.allclose(
                cam.look_at, pose.look_at, atol=1e-3
            ):
                return cam
        time.sleep(0.2)
    raise AssertionError("the page's camera was not framed")


def _magenta(png: bytes) -> np.ndarray:
    """(n, 2) pixel coordinates (x, y) of the screenshot's magenta pixels (lit or shaded)."""
    import io

    from PIL import Image

    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mask = (r > 90) & (b > 90) & (g < 0.45 * np.minimum(r, b)) & (np.abs(r - b) < 60)
    ys, xs = np.nonzero(mask)
    return np.stack([xs, ys], axis=1)


@pytest.mark.parametrize("window", WINDOWS, ids=[f"{w}x{h}" for w, h in WINDOWS])
def test_the_arm_is_framed_left_of_the_control_panel(
    dashboard: Any, chromium: Any, window: tuple[int, int]
) -> None:
    before = set(dashboard.server.get_clients())
    page = chromium.new_page(viewport={"width": window[0], "height": window[1]})
    try:
        page.set_default_timeout(60_000)
        page.goto(dashboard.url)
        page.get_by_role("button", name="Apply impedance").wait_for()
        cam = _framed_camera(dashboard, before)
        # viser's notice about software WebGL (this headless browser) sits over the canvas's top left
        notice = page.locator(".mantine-Notification-root", has_text="Software WebGL")
        if notice.count():
            notice.locator("button").first.click()
            notice.wait_for(state="detached")
        time.sleep(1.0)  # a frame with the camera as reported
        layout = page.evaluate(_LAYOUT_JS)
        png = page.screenshot()
        cam = _framed_camera(dashboard, before)  # the operator did not move it meanwhile
        pose = CameraPose(tuple(cam.position), tuple(cam.look_at), float(cam.fov))
        cx, cy, cw, ch = layout["canvas"]
        px, _, pw, _ = layout["panel"]
        assert cam.aspect == pytest.approx(cw / ch, rel=0.01)
        assert px > cx and px + pw <= window[0], layout  # the panel floats over the canvas's right part

        def to_page(points: np.ndarray) -> np.ndarray:
            return project(points, pose, cam.aspect) * ch + (cx, cy)

        # rendering: every marker shows where the reported camera puts it, left of the panel
        blobs = _magenta(png)
        assert blobs.size, "no marker in the screenshot"
        for p, uv in zip(marker_points(), to_page(marker_points()), strict=True):
            near = blobs[np.hypot(*(blobs - uv).T) <= MARKER_PX]
            assert len(near) >= 10, f"marker at {p} not seen near {uv} (window {window})"
        assert blobs[:, 0].min() >= cx and blobs[:, 0].max() < px, (
            blobs[:, 0].min(),
            blobs[:, 0].max(),
            layout,
        )
        assert blobs[:, 1].min() >= cy and blobs[:, 1].max() < cy + ch
        # projection: the arm over the whole paper motion
        uv = to_page(arm_points())
        assert np.all(np.isfinite(uv))
        assert uv[:, 0].min() >= cx and uv[:, 0].max() < px, (uv[:, 0].min(), uv[:, 0].max(), layout)
        assert uv[:, 1].min() >= cy and uv[:, 1].max() < cy + ch
    finally:
        page.close()
