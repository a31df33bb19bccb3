"""The 3D view's framing (``dashboard.camera``): what it frames holds the arm over the paper's motion, the
camera puts it in the canvas left of the control panel at the common window sizes, and a client is
re-framed when its canvas changes shape until the operator moves the camera."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from arm_motion import FACE_X, arm_points

from dashboard.camera import (
    ArmFraming,
    CameraPose,
    frame,
    free_area,
    project,
    subject_points,
    view_basis,
)
from wamrt.trajectory import PaperTrajectory

PLOT_PANEL_PX = 624
"""Where the canvas begins: the docked plot panel's 620 px and its border (measured in Chromium)."""
CONTROL_PANEL_PX = (15, 384)
"""The floating control panel: its right margin and width (measured in Chromium), CSS px."""
WINDOWS = ((1400, 900), (1920, 1080), (1280, 720))


def test_the_framed_box_holds_the_arm_over_the_paper_motion_and_the_surface_face() -> None:
    box = subject_points(FACE_X)
    lo, hi = box.min(axis=0), box.max(axis=0)
    pts = arm_points()
    assert np.all(pts >= lo) and np.all(pts <= hi), (pts.min(axis=0), pts.max(axis=0), lo, hi)
    # the surface's face and the reference's deepest point (x_contact, beyond the face) are inside too
    assert lo[0] < FACE_X < hi[0] and PaperTrajectory().x_contact < hi[0]
    # and the box is not much more than that (the arm would be drawn small for nothing)
    assert np.all(hi - lo < 1.25 * (pts.max(axis=0) - pts.min(axis=0)))


def _canvas(window: tuple[int, int]) -> tuple[float, float]:
    """(width, height) of the 3D canvas in a window, CSS px."""
    return window[0] - PLOT_PANEL_PX, window[1]


@pytest.mark.parametrize("window", WINDOWS)
def test_the_subject_lands_left_of_the_control_panel(window: tuple[int, int]) -> None:
    w, h = _canvas(window)
    aspect = w / h
    pose = frame(subject_points(FACE_X), aspect)
    uv = project(arm_points(), pose, aspect) * h  # canvas px
    panel_left = window[0] - sum(CONTROL_PANEL_PX) - PLOT_PANEL_PX
    assert np.all(np.isfinite(uv))
    assert uv[:, 0].min() > 0 and uv[:, 0].max() < panel_left, (uv[:, 0].min(), uv[:, 0].max(), panel_left)
    assert uv[:, 1].min() > 0 and uv[:, 1].max() < h
    # at least a fifth of the canvas height for the arm: visible, not a speck
    assert uv[:, 1].max() - uv[:, 1].min() > 0.2 * h


@pytest.mark.parametrize("aspect", [0.6, 0.91, 1.2, 2.0])
def test_the_camera_is_the_closest_that_keeps_the_subject_in_the_area(aspect: float) -> None:
    pts = subject_points(FACE_X)
    x0, x1, y0, y1 = free_area(aspect)
    pose = frame(pts, aspect)
    uv = project(pts, pose, aspect)
    tol = 1e-6
    assert np.all(uv[:, 0] >= x0 - tol) and np.all(uv[:, 0] <= x1 + tol)
    assert np.all(uv[:, 1] >= y0 - tol) and np.all(uv[:, 1] <= y1 + tol)
    # tight on one axis: both of its edges are reached
    tight_x = math.isclose(uv[:, 0].min(), x0, abs_tol=1e-4) and math.isclose(
        uv[:, 0].max(), x1, abs_tol=1e-4
    )
    tight_y = math.isclose(uv[:, 1].min(), y0, abs_tol=1e-4) and math.isclose(
        uv[:, 1].max(), y1, abs_tol=1e-4
    )
    assert tight_x or tight_y
    # the camera looks along the chosen direction and its look-at point is on its axis
    d = np.subtract(pose.look_at, pose.position)
    assert np.allclose(d / np.linalg.norm(d), view_basis()[2])


def test_a_wider_canvas_gives_the_subject_more_room() -> None:
    pts = subject_points(FACE_X)
    widths = []
    for window in WINDOWS:
        w, h = _canvas(window)
        uv = project(pts, frame(pts, w / h), w / h) * h
        widths.append(uv[:, 0].max() - uv[:, 0].min())
    assert widths[1] > widths[0] > widths[2]


def test_project_matches_a_hand_computed_point() -> None:
    # camera 2 m in front of the origin looking along +y, 90 degrees vertical field of view, square canvas
    pose = CameraPose((0.0, -2.0, 0.0), (0.0, 0.0, 0.0), math.pi / 2)
    uv = project(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 1.0], [0.0, -3.0, 0.0]]), pose, 1.0)
    assert uv[0] == pytest.approx([0.5, 0.5])
    assert uv[1] == pytest.approx([0.75, 0.25])  # right and up: 1 m at 2 m with tan(45 deg) = 1
    assert np.all(np.isnan(uv[2]))  # behind the camera


# -- per-client framing --------------------------------------------------------------------------------


class FakeCamera:
    """What ``ArmFraming`` uses of a viser client's camera; records what is set."""

    def __init__(self, client: Any, pose: CameraPose, aspect: float) -> None:
        self.client = client
        self.position = np.array(pose.position)
        self.look_at = np.array(pose.look_at)
        self.fov = pose.fov
        self.up_direction = np.array([0.0, 0.0, 1.0])
        self.aspect = aspect
        self.sets = 0
        self.callbacks: list[Any] = []

    def on_update(self, cb: Any) -> None:
        self.callbacks.append(cb)

    def __setattr__(self, name: str, value: Any) -> None:
        if name == "look_at" and "sets" in self.__dict__:
            self.__dict__["sets"] += 1
        super().__setattr__(name, np.asarray(value) if name in ("position", "look_at") else value)

    def report(self) -> None:
        for cb in self.callbacks:
            cb(self)


class FakeServer:
    def __init__(self) -> None:
        self.initial_camera = SimpleNamespace(fov=0.0, position=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, 0.0))
        self.connect: list[Any] = []

    def on_client_connect(self, cb: Any) -> None:
        self.connect.append(cb)

    def on_client_disconnect(self, cb: Any) -> None:
        pass


class _Atomic:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *a: object) -> None:
        return None


def _client(server: FakeServer, framing: ArmFraming, aspect: float) -> FakeCamera:
    client = SimpleNamespace(client_id=7, atomic=_Atomic)
    client.camera = FakeCamera(client, framing.initial, aspect)
    for cb in server.connect:
        cb(client)
    return client.camera


def test_a_client_is_framed_for_its_canvas_until_the_operator_moves_the_camera() -> None:
    server = FakeServer()
    framing = ArmFraming(server, FACE_X)
    assert server.initial_camera.position == framing.initial.position
    cam = _client(server, framing, aspect=1.7)  # first report: the plot panel not docked yet
    cam.report()
    first = framing.framed_pose(7)
    assert first == frame(subject_points(FACE_X), 1.7) and cam.sets == 1
    assert np.allclose(cam.position, first.position) and np.allclose(cam.look_at, first.look_at)
    cam.report()  # the client's echo of the same pose and canvas: nothing to do
    assert cam.sets == 1
    cam.aspect = 0.86  # the plot panel docked: the canvas is narrower
    cam.report()
    second = framing.framed_pose(7)
    assert cam.sets == 2 and second != first and second == frame(subject_points(FACE_X), 0.86)
    framed = cam.position
    cam.position = framed + np.array([0.3, 0.0, 0.0])  # a report from before the framing arrived: not a move
    cam.report()
    assert framing.framed_pose(7) == second
    cam.position = framed
    cam.report()  # the browser has the framing
    cam.position = framed + np.array([0.3, 0.0, 0.0])  # the operator orbits / pans
    cam.report()
    cam.aspect = 1.2  # and then resizes the window: the view stays theirs
    cam.report()
    assert cam.sets == 2 and framing.framed_pose(7) is None
