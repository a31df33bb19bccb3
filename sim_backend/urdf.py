"""The planar WAM URDF, rendered from a parameter set (the checked-in file is the true set).

Joint frames follow the project's model: the arm moves in the world x-z plane about +y axes; WAM joint 2
(``wam_j2``, shoulder pitch) at the base origin and WAM joint 4 (``wam_j4``, elbow) at (0.045, 0, 0.55) in
the upper-arm frame. Joints 1 and 3 are held at 0 by the emulated fixture and are not in the file. The only
collision shape is a small sphere centred on the tool point, so that contact starts when the sphere touches
the surface; visual shapes are for the dashboard.
"""

from __future__ import annotations

import math
from pathlib import Path

from wamrt.model.params import TRUE_PARAMS, PlanarWamParams

URDF_PATH = Path(__file__).with_name("urdf") / "planar_wam.urdf"
TOOL_RADIUS = 0.01
"""Radius of the tool sphere, m."""


def _rod(length_u: float, length_v: float, radius: float, rgba: str) -> str:
    """A cylinder visual from the link origin to (u, v)."""
    length = math.hypot(length_u, length_v)
    pitch = math.atan2(length_u, length_v)
    return (
        f'    <visual>\n      <origin xyz="{length_u / 2:.6g} 0 {length_v / 2:.6g}" rpy="0 {pitch:.6g} 0"/>\n'
        f'      <geometry><cylinder radius="{radius}" length="{length:.6g}"/></geometry>\n'
        f'      <material name="m{rgba.replace(" ", "_")}"><color rgba="{rgba}"/></material>\n'
        "    </visual>\n"
    )


def _inertial(mass: float, cu: float, cv: float, iyy: float) -> str:
    # Only Iyy (about the joint axes) enters planar motion; ixx and izz are plausible positive values.
    return (
        "    <inertial>\n"
        f'      <origin xyz="{cu!r} 0 {cv!r}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass!r}"/>\n'
        f'      <inertia ixx="{iyy!r}" ixy="0" ixz="0" iyy="{iyy!r}" iyz="0" izz="{iyy * 0.1!r}"/>\n'
        "    </inertial>\n"
    )


def render_urdf(p: PlanarWamParams = TRUE_PARAMS, q1_lower: float = -2.2, q1_upper: float = 2.0) -> str:
    """URDF text for parameter set ``p``. Joint limits in rad (J2 stop widened to -2.2 for the paper's
    start pose; J4 -0.9 .. 3.15, so that libbarrett's home pose q4 = 3.13 is reachable)."""
    return f"""<?xml version="1.0"?>
<!-- Planar Barrett WAM (WAM J2 shoulder pitch, J4 elbow), parameter set "{p.name}".
     Rendered by sim_backend/urdf.py; do not edit by hand. -->
<robot name="planar_wam">
  <link name="base">
    <inertial>
      <mass value="0"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1" rpy="0 0 0"/>
      <geometry><box size="0.18 0.18 0.2"/></geometry>
      <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
    </visual>
  </link>
  <joint name="wam_j2" type="revolute">
    <parent link="base"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="{q1_lower}" upper="{q1_upper}" effort="60" velocity="10"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="upper_arm">
{_inertial(p.m1, p.c1u, p.c1v, p.I1)}{_rod(p.a1u, p.a1v, 0.045, "0.8 0.8 0.82 1")}  </link>
  <joint name="wam_j4" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="{p.a1u!r} 0 {p.a1v!r}" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.9" upper="3.15" effort="30" velocity="10"/>
    <dynamics damping="0" friction="0"/>
  </joint>
  <link name="forearm">
{_inertial(p.m2, p.c2u, p.c2v, p.I2)}{_rod(p.a2u, p.a2v, 0.03, "0.25 0.45 0.85 1")}    <collision>
      <origin xyz="{p.a2u!r} 0 {p.a2v!r}" rpy="0 0 0"/>
      <geometry><sphere radius="{TOOL_RADIUS}"/></geometry>
    </collision>
    <visual>
      <origin xyz="{p.a2u!r} 0 {p.a2v!r}" rpy="0 0 0"/>
      <geometry><sphere radius="{TOOL_RADIUS}"/></geometry>
      <material name="tool_orange"><color rgba="1.0 0.55 0.1 1"/></material>
    </visual>
  </link>
</robot>
"""


def write_default_urdf(path: Path = URDF_PATH) -> Path:
    """Regenerate the checked-in URDF of the true parameter set."""
    path.write_text(render_urdf(TRUE_PARAMS))
    return path


if __name__ == "__main__":
    print(write_default_urdf())
