"""The arm over the paper's motion as points on its surface, for the camera tests (``test_camera``, the
browser's ``test_dashboard_camera``)."""

from __future__ import annotations

import numpy as np

from dashboard.urdf_scene import parse_urdf
from sim_backend.urdf import TOOL_RADIUS, URDF_PATH
from wamrt.config import EmulatorSettings
from wamrt.model import PlanarWamModel
from wamrt.model.ik import inverse_kinematics
from wamrt.model.kinematics import elbow_position, forward_kinematics
from wamrt.model.params import TRUE_PARAMS
from wamrt.trajectory import PaperTrajectory

FACE_X = EmulatorSettings().surface_x + TOOL_RADIUS
"""The surface's face (m): where the tool's centre stops."""


def _geometry() -> tuple[np.ndarray, float, float]:
    """From the URDF: the base box's corners (8, 3), the upper arm's and the forearm's radii (m)."""
    robot = parse_urdf(URDF_PATH)
    base = next(v for v in robot.visuals["base"] if v.kind == "box")
    half = np.array(base.size) / 2.0
    corners = np.array(
        [np.add(base.xyz, half * (sx, sy, sz)) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
    )
    upper = next(v for v in robot.visuals["upper_arm"] if v.kind == "cylinder")
    fore = next(v for v in robot.visuals["forearm"] if v.kind == "cylinder")
    return corners, upper.size[0], fore.size[0]


def arm_points(duration: float = 10.0, n: int = 400) -> np.ndarray:
    """Points (m, world) on the arm over the paper's motion and on the tool's reference path: the base
    box's corners; at ``n`` instants the links' axes (shoulder, elbow, tool) pushed out by the links'
    radii (x, y and z) and the reference point."""
    model = PlanarWamModel.from_params(TRUE_PARAMS)
    ref = PaperTrajectory().sampler()
    corners, r_upper, r_fore = _geometry()
    out = [tuple(c) for c in corners]
    for t in np.linspace(0.0, duration, n):
        x_ref = ref.sample(float(t)).x
        q = inverse_kinematics(model, x_ref, elbow_positive=True)
        elbow, tool = elbow_position(model, q), forward_kinematics(model, q)
        out.append((x_ref[0], 0.0, x_ref[1]))
        for (px, pz), rad in (((0.0, 0.0), r_upper), (elbow, r_upper), (tool, r_fore)):
            for dx, dz in ((rad, 0.0), (-rad, 0.0), (0.0, rad), (0.0, -rad)):
                for dy in (rad, -rad):
                    out.append((px + dx, dy, pz + dz))
    return np.array(out)
