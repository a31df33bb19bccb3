"""The arm in the viser scene, built from the shared URDF (``sim_backend/urdf/planar_wam.urdf``).

A small reader for what that URDF uses (a serial chain of revolute joints; box, cylinder and sphere
visuals with colours), so that the dashboard needs no mesh or URDF library: every joint is a scene node
holding its fixed origin, with a child rotated by the joint angle; visuals hang under the rotated node.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

Quat = tuple[float, float, float, float]


def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def axis_angle(axis: tuple[float, float, float], angle: float) -> Quat:
    n = math.sqrt(sum(a * a for a in axis)) or 1.0
    s = math.sin(angle / 2.0) / n
    return (math.cos(angle / 2.0), axis[0] * s, axis[1] * s, axis[2] * s)


def rpy_quat(rpy: tuple[float, float, float]) -> Quat:
    """URDF roll-pitch-yaw (fixed axes x, y, z): R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = rpy
    return quat_mul(axis_angle((0, 0, 1), y), quat_mul(axis_angle((0, 1, 0), p), axis_angle((1, 0, 0), r)))


def _floats(text: str | None, n: int, default: float = 0.0) -> tuple[float, ...]:
    if not text:
        return (default,) * n
    vals = tuple(float(v) for v in text.split())
    return vals if len(vals) == n else (default,) * n


@dataclass
class Visual:
    kind: str  # box | cylinder | sphere
    xyz: tuple[float, ...]
    rpy: tuple[float, ...]
    size: tuple[float, ...]  # box: (x, y, z); cylinder: (radius, length); sphere: (radius,)
    rgba: tuple[float, ...] = (0.7, 0.7, 0.7, 1.0)


@dataclass
class Joint:
    name: str
    parent: str
    child: str
    xyz: tuple[float, ...]
    rpy: tuple[float, ...]
    axis: tuple[float, ...]


@dataclass
class Robot:
    visuals: dict[str, list[Visual]] = field(default_factory=dict)
    joints: list[Joint] = field(default_factory=list)
    root: str = ""


def parse_urdf(path: Path) -> Robot:
    """Links' visuals and the joints (movable ones in chain order from the root)."""
    tree = ET.parse(path).getroot()
    materials: dict[str, tuple[float, ...]] = {}
    for m in tree.iter("material"):
        c = m.find("color")
        if m.get("name") and c is not None:
            materials[str(m.get("name"))] = _floats(c.get("rgba"), 4, 0.7)
    robot = Robot()
    for link in tree.findall("link"):
        vis: list[Visual] = []
        for v in link.findall("visual"):
            o = v.find("origin")
            xyz = _floats(o.get("xyz") if o is not None else None, 3)
            rpy = _floats(o.get("rpy") if o is not None else None, 3)
            g = v.find("geometry")
            if g is None:
                continue
            rgba: tuple[float, ...] = (0.7, 0.7, 0.7, 1.0)
            mat = v.find("material")
            if mat is not None:
                c = mat.find("color")
                if c is not None:
                    rgba = _floats(c.get("rgba"), 4, 0.7)
                elif mat.get("name") in materials:
                    rgba = materials[str(mat.get("name"))]
            if (b := g.find("box")) is not None:
                vis.append(Visual("box", xyz, rpy, _floats(b.get("size"), 3, 0.05), rgba))
            elif (c := g.find("cylinder")) is not None:
                vis.append(
                    Visual(
                        "cylinder",
                        xyz,
                        rpy,
                        (float(c.get("radius", 0.02)), float(c.get("length", 0.1))),
                        rgba,
                    )
                )
            elif (s := g.find("sphere")) is not None:
                vis.append(Visual("sphere", xyz, rpy, (float(s.get("radius", 0.02)),), rgba))
        robot.visuals[str(link.get("name"))] = vis
    children: dict[str, Joint] = {}
    child_links = set()
    for j in tree.findall("joint"):
        o = j.find("origin")
        a = j.find("axis")
        p, c = j.find("parent"), j.find("child")
        if p is None or c is None:
            continue
        joint = Joint(
            str(j.get("name")),
            str(p.get("link")),
            str(c.get("link")),
            _floats(o.get("xyz") if o is not None else None, 3),
            _floats(o.get("rpy") if o is not None else None, 3),
            _floats(a.get("xyz") if a is not None else None, 3, 0.0) if a is not None else (1.0, 0.0, 0.0),
        )
        children[joint.parent] = joint
        child_links.add(joint.child)
    roots = [name for name in robot.visuals if name not in child_links]
    robot.root = roots[0] if roots else next(iter(robot.visuals), "")
    name = robot.root
    while name in children:
        robot.joints.append(children[name])
        name = children[name].child
    return robot


class UrdfArm:
    """The arm's scene nodes; ``update(q)`` turns the joints (q in the URDF's joint order)."""

    def __init__(self, server: Any, path: Path, root: str = "/arm") -> None:
        self.robot = parse_urdf(path)
        sc = server.scene
        self._rot_nodes: list[Any] = []
        node = root
        sc.add_frame(node, show_axes=False)
        self._add_visuals(sc, node, self.robot.visuals.get(self.robot.root, []))
        for j in self.robot.joints:
            node = f"{node}/{j.name}"
            sc.add_frame(node, show_axes=False, position=j.xyz, wxyz=rpy_quat((j.rpy[0], j.rpy[1], j.rpy[2])))
            node = f"{node}/q"
            self._rot_nodes.append(sc.add_frame(node, show_axes=False))
            self._add_visuals(sc, node, self.robot.visuals.get(j.child, []))

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.robot.joints]

    @staticmethod
    def _add_visuals(sc: Any, node: str, visuals: list[Visual]) -> None:
        for i, v in enumerate(visuals):
            name = f"{node}/visual{i}"
            color = tuple(int(255 * c) for c in v.rgba[:3])
            wxyz = rpy_quat((v.rpy[0], v.rpy[1], v.rpy[2]))
            opacity = v.rgba[3] if len(v.rgba) > 3 and v.rgba[3] < 1.0 else None
            if v.kind == "box":
                sc.add_box(name, color=color, dimensions=v.size, position=v.xyz, wxyz=wxyz, opacity=opacity)
            elif v.kind == "cylinder":
                sc.add_cylinder(
                    name,
                    radius=v.size[0],
                    height=v.size[1],
                    color=color,
                    position=v.xyz,
                    wxyz=wxyz,
                    opacity=opacity,
                )
            else:
                sc.add_icosphere(name, radius=v.size[0], color=color, position=v.xyz, opacity=opacity)

    def update(self, q: tuple[float, ...] | list[float]) -> None:
        for node, j, angle in zip(self._rot_nodes, self.robot.joints, q, strict=False):
            node.wxyz = axis_angle((j.axis[0], j.axis[1], j.axis[2]), float(angle))
