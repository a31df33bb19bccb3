"""The 3D view's camera: it frames the arm, the surface and the tool's path in the part of the canvas the
control panel leaves free.

The canvas is the window right of the docked plot panel; viser's control panel floats over its right
edge (``control_width="large"``: 24 em = 384 CSS px, plus its 16 px margins). A camera message reports
the canvas in device pixels, whose ratio to CSS pixels viser changes at run time (its performance
monitor), so only the canvas's aspect is known for sure. The framing therefore works in units of the
canvas height: the control panel takes ``PANEL_RESERVE_PX / MIN_HEIGHT_PX`` of them at the right, which
is what it takes in a window ``MIN_HEIGHT_PX`` tall and more than it takes in a taller one.

Frame: the scene's world frame (``dashboard.urdf_scene``): x forward toward the surface, z up, the arm's
plane y = 0; lengths in m, angles in rad.

Each client is framed when its first camera message arrives and again whenever its canvas changes shape
(the plot panel docking after the first frame, a resized window), until the operator moves the camera:
from then on the view is theirs. viser has no off-centre projection, so the camera looks at a point
right of the arm (the canvas's centre is behind the control panel); orbiting turns about that point.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

SUBJECT_X = (-0.62, 0.06)
"""What is framed along x (m): from behind the elbow's farthest reach during the paper's motion to this
far beyond the surface's face (added to the face's x)."""
SUBJECT_Z = (-0.30, 0.72)
"""What is framed along z (m): from the elbow's lowest point (the motion's start, below the base) to
above the tool's highest."""
SUBJECT_HALF_DEPTH = 0.1
"""Half the framed depth along y (m): the links' radius with room to spare."""

PANEL_RESERVE_PX = 384 + 2 * 16
"""The control panel's width and its margins (CSS px)."""
MIN_HEIGHT_PX = 720
"""The smallest window height (CSS px) for which the control panel is sure to be left clear."""
MIN_FREE_FRACTION = 0.25
"""A canvas too narrow for the reserve: frame in this fraction of its width (the left part)."""
MARGIN = (0.04, 0.03, 0.05, 0.05)
"""Margins of the framed area (left, right, top, bottom), in canvas heights."""

FOV = math.radians(40.0)
"""Vertical field of view (rad): narrow enough that the arm's plane looks undistorted."""
AZIMUTH = math.radians(15.0)
"""The camera's turn from looking straight along +y toward looking along +x (rad): it stands to the
arm's side of the surface and sees the face the tool presses on."""
ELEVATION = math.radians(10.0)
"""How far the camera looks down (rad)."""
POSE_TOLERANCE_M = 1e-3
"""A reported camera within this of the one set (m) has not been moved by the operator."""


@dataclass(frozen=True)
class CameraPose:
    """A perspective camera: position and look-at point (m, world frame), vertical field of view (rad);
    up is +z."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float


def subject_points(surface_face_x: float) -> np.ndarray:
    """The corners (8, 3) of the box to frame, m: the arm over the paper's motion, the tool's path and
    the surface's face at ``surface_face_x``."""
    xs = (SUBJECT_X[0], surface_face_x + SUBJECT_X[1])
    return np.array(
        [(x, y, z) for x in xs for y in (-SUBJECT_HALF_DEPTH, SUBJECT_HALF_DEPTH) for z in SUBJECT_Z],
        dtype=float,
    )


def view_basis(
    azimuth: float = AZIMUTH, elevation: float = ELEVATION
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, forward) unit vectors of the camera in the world frame."""
    ce = math.cos(elevation)
    f = np.array([math.sin(azimuth) * ce, math.cos(azimuth) * ce, -math.sin(elevation)])
    r = np.cross(f, (0.0, 0.0, 1.0))
    r /= np.linalg.norm(r)
    return r, np.cross(r, f), f


def free_area(aspect: float) -> tuple[float, float, float, float]:
    """The area to frame in (x0, x1, y0, y1), canvas heights from the canvas's top-left corner (x right,
    y down), for a canvas of width / height ``aspect``."""
    free = max(aspect - PANEL_RESERVE_PX / MIN_HEIGHT_PX, MIN_FREE_FRACTION * aspect)
    ml, mr, mt, mb = MARGIN
    return ml, max(free - mr, ml + 1e-3), mt, 1.0 - mb


def project(points: np.ndarray, pose: CameraPose, aspect: float) -> np.ndarray:
    """(n, 2) canvas coordinates of world points (n, 3), in canvas heights from the top-left corner (x
    right, y down), as three.js projects them (vertical field of view, up +z); NaN behind the camera."""
    c, t = np.asarray(pose.position, float), np.asarray(pose.look_at, float)
    f = (t - c) / np.linalg.norm(t - c)
    r = np.cross(f, (0.0, 0.0, 1.0))
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = np.asarray(points, float) - c
    depth = d @ f
    k = math.tan(pose.fov / 2.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ndc_x = (d @ r) / (depth * k * aspect)
        ndc_y = (d @ u) / (depth * k)
    out = np.stack([(ndc_x + 1.0) * aspect / 2.0, (1.0 - ndc_y) / 2.0], axis=1)
    out[depth <= 0] = np.nan
    return out


def frame(
    points: np.ndarray,
    aspect: float,
    area: tuple[float, float, float, float] | None = None,
    fov: float = FOV,
    basis: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
) -> CameraPose:
    """The closest camera along ``basis``'s view direction (default ``view_basis()``) whose image of
    ``points`` lies in ``area`` (``free_area(aspect)`` by default; canvas heights, as ``free_area``).

    A point's canvas coordinate is linear in the camera's lateral position for a given depth, so each
    depth gives an interval of lateral positions that keeps every point inside; the camera is the
    nearest depth (bisection) whose intervals are not empty, at their middle."""
    r, u, f = basis or view_basis()
    x0, x1, y0, y1 = area or free_area(aspect)
    k = math.tan(fov / 2.0)
    # The area's edges in normalised device coordinates (x right, y up, -1 .. 1).
    nx0, nx1 = 2.0 * x0 / aspect - 1.0, 2.0 * x1 / aspect - 1.0
    ny0, ny1 = 1.0 - 2.0 * y1, 1.0 - 2.0 * y0
    pts = np.asarray(points, float)
    pr, pu, pf = pts @ r, pts @ u, pts @ f

    def lateral(cf: float) -> tuple[float, float, float, float]:
        d = pf - cf
        return (
            float(np.max(pr - nx1 * k * aspect * d)),
            float(np.min(pr - nx0 * k * aspect * d)),
            float(np.max(pu - ny1 * k * d)),
            float(np.min(pu - ny0 * k * d)),
        )

    def fits(cf: float) -> bool:
        rl, rh, ul, uh = lateral(cf)
        return rl <= rh and ul <= uh

    near = float(pf.min()) - 0.05
    far = near - 1.0
    while not fits(far):
        far = near - 2.0 * (near - far)
    for _ in range(60):
        mid = 0.5 * (near + far)
        if fits(mid):
            far = mid
        else:
            near = mid
    rl, rh, ul, uh = lateral(far)
    cr, cu, cf = 0.5 * (rl + rh), 0.5 * (ul + uh), far
    position = cr * r + cu * u + cf * f
    look_at = position + f * (float(pf.mean()) - cf)
    return CameraPose(_vec(position), _vec(look_at), fov)


def _vec(v: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    return float(v[0]), float(v[1]), float(v[2])


ASSUMED_ASPECT = (1400 - 624) / 900
"""The canvas of a 1400 x 900 window (the plot panel takes 624 px): the initial camera's, shown before
a client's first camera message."""


class ArmFraming:
    """Frames the arm for every client of a viser server (see the module docstring)."""

    def __init__(self, server: Any, surface_face_x: float) -> None:
        self.points = subject_points(surface_face_x)
        self._lock = threading.Lock()
        self._aspect: dict[int, float] = {}
        """Client id -> the canvas aspect it was last framed for."""
        self._poses: dict[int, list[CameraPose]] = {}
        """Client id -> the poses it was given, newest last (a report in flight may show an older one)."""
        self._released: set[int] = set()
        """Clients whose camera the operator has moved."""
        self._confirmed: set[int] = set()
        """Clients that have reported the pose they were last framed with (until then a report of another
        pose is the browser still applying it, not the operator's move)."""
        self.initial = frame(self.points, ASSUMED_ASPECT)
        cam = server.initial_camera
        cam.fov = self.initial.fov
        cam.position = self.initial.position
        cam.look_at = self.initial.look_at
        server.on_client_connect(self._on_connect)
        server.on_client_disconnect(self._on_disconnect)

    def _on_connect(self, client: Any) -> None:
        client.camera.on_update(self._on_camera)

    def _on_disconnect(self, client: Any) -> None:
        cid = int(client.client_id)
        with self._lock:
            self._aspect.pop(cid, None)
            self._poses.pop(cid, None)
            self._released.discard(cid)
            self._confirmed.discard(cid)

    def _on_camera(self, camera: Any) -> None:
        cid = int(camera.client.client_id)
        aspect = float(camera.aspect)
        if not math.isfinite(aspect) or aspect <= 0.0:
            return
        with self._lock:
            if cid in self._released:
                return
            given = self._poses.setdefault(cid, [self.initial])
            if cid in self._aspect:
                if _same_pose(camera, given[-1]):
                    self._confirmed.add(cid)
                elif not any(_same_pose(camera, p) for p in given):
                    if cid in self._confirmed:  # it had the framing, and now it has moved: the operator
                        self._released.add(cid)
                    return
            if cid in self._aspect and abs(self._aspect[cid] - aspect) < 1e-3:
                return
            pose = frame(self.points, aspect)
            self._aspect[cid] = aspect
            self._confirmed.discard(cid)
            given.append(pose)
            del given[:-3]
        with camera.client.atomic():
            camera.fov = pose.fov
            camera.position = pose.position
            camera.look_at = pose.look_at
            camera.up_direction = (0.0, 0.0, 1.0)

    def framed_pose(self, client_id: int) -> CameraPose | None:
        """The pose a client was last framed with (None: not yet, or the operator has moved it)."""
        with self._lock:
            if client_id in self._released or client_id not in self._aspect:
                return None
            return self._poses[client_id][-1]


def _same_pose(camera: Any, pose: CameraPose) -> bool:
    return bool(
        np.allclose(camera.position, pose.position, atol=POSE_TOLERANCE_M)
        and np.allclose(camera.look_at, pose.look_at, atol=POSE_TOLERANCE_M)
    )
