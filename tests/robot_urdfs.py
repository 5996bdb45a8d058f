"""Generated third-party-style arms for the robot tests: n revolute joints (some continuous), a
two-finger gripper with a mimic joint, collision and visual meshes as STL files (trimesh boxes)
behind ``package://``, as a ROS description package lays them out.

Layout written by :func:`write_arm`::

    root/<package>/urdf/<name>.urdf         mesh references package://<package>/meshes/...
    root/<package>/meshes/collision/*.stl
    root/<package>/meshes/visual/*.stl
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

#: Link length and cross-section of the generated arms, m.
LENGTH = 0.3
WIDTH = 0.1


def _box_stl(path: Path, extents: Sequence[float], centre: Sequence[float]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(centre)
    box.export(path)


def write_arm(root: Path, n: int = 6, *, name: str | None = None, package: str | None = None,
              continuous: Sequence[int] = (), gripper: bool = True, overlapping_fingers: bool = True,
              primitives: bool = False, collision: bool = True,
              limits: dict[int, tuple[float, float]] | None = None) -> Path:
    """Write an n-joint arm; returns the URDF's path.

    Parameters
    ----------
    root : Path
        Folder the description package goes into.
    n : int
        Revolute joints (axes alternate z, y, y, z, y, ...: the arm can fold onto itself).
    continuous : sequence of int
        Indices (0-based) of joints written as ``continuous`` (no position limits).
    gripper : bool
        Add a hand (fixed) with two prismatic fingers, the second mimicking the first.
    overlapping_fingers : bool
        Fingers whose boxes overlap at every opening (an "always in collision" pair).
    primitives : bool
        Use ``<box>`` collision elements for the base (mixed with meshes elsewhere).
    collision : bool
        Write ``<collision>`` elements at all.
    limits : dict, optional
        Joint index -> (lower, upper) rad, replacing the default ±2.9 / ±3.1.
    """
    name = name or f"arm{n}"
    package = package or f"{name}_description"
    pkg = root / package
    links: list[str] = []
    joints: list[str] = []

    def link(lname: str, extents: Sequence[float], centre: Sequence[float]) -> None:
        _box_stl(pkg / "meshes" / "collision" / f"{lname}.stl", extents, centre)
        _box_stl(pkg / "meshes" / "visual" / f"{lname}.stl", extents, centre)
        ref = f"package://{package}/meshes"
        col = (f'<collision><geometry><mesh filename="{ref}/collision/{lname}.stl"/></geometry></collision>'
               if collision else "")
        links.append(
            f'<link name="{lname}"><visual><geometry><mesh filename="{ref}/visual/{lname}.stl"/></geometry>'
            f'</visual>{col}<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" '
            f'ixz="0" iyz="0"/></inertial></link>')

    base_extents = (0.2, 0.2, 0.1)
    if primitives and collision:
        links.append('<link name="base_link"><collision><origin xyz="0 0 0.05"/><geometry>'
                     '<box size="0.2 0.2 0.1"/></geometry></collision></link>')
    else:
        link("base_link", base_extents, (0, 0, 0.05))
    parent, z0 = "base_link", 0.1
    for i in range(n):
        child = f"link{i + 1}"
        # a short gap (1 cm) between a link's end and the next joint keeps neighbours apart
        link(child, (WIDTH, WIDTH, LENGTH - 0.02), (0, 0, 0.01 + (LENGTH - 0.02) / 2))
        axis = "0 0 1" if i % 3 == 0 else "0 1 0"
        kind = "continuous" if i in continuous else "revolute"
        lo, hi = (limits or {}).get(i, (-2.9, 2.9) if i % 3 else (-3.1, 3.1))
        lim = ('<limit effort="10" velocity="2.5"/>' if kind == "continuous"
               else f'<limit lower="{lo}" upper="{hi}" effort="10" velocity="{2.0 + 0.1 * i:.1f}"/>')
        joints.append(f'<joint name="joint{i + 1}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
                      f'<origin xyz="0 0 {z0 if i == 0 else LENGTH}"/><axis xyz="{axis}"/>{lim}</joint>')
        parent = child
    joints.append(f'<joint name="tool_joint" type="fixed"><parent link="{parent}"/><child link="tool0"/>'
                  f'<origin xyz="0 0 {LENGTH}"/></joint>')
    links.append('<link name="tool0"/>')
    if gripper:
        link("hand", (0.1, 0.04, 0.04), (0, 0, 0.02))
        joints.append('<joint name="hand_joint" type="fixed"><parent link="tool0"/><child link="hand"/></joint>')
        half = 0.03 if overlapping_fingers else 0.005
        for side, sign in (("left", 1), ("right", -1)):
            link(f"finger_{side}", (2 * half + 0.01, 0.02, 0.05), (sign * 0.005, 0, 0.025))
            mimic = '<mimic joint="finger_joint"/>' if side == "right" else ""
            jname = "finger_joint" if side == "left" else "finger_joint_mimic"
            joints.append(f'<joint name="{jname}" type="prismatic"><parent link="hand"/>'
                          f'<child link="finger_{side}"/><origin xyz="{sign * 0.01} 0 0.04"/>'
                          f'<axis xyz="{sign} 0 0"/><limit lower="0" upper="0.01" effort="5" velocity="0.1"/>'
                          f'{mimic}</joint>')
    (pkg / "urdf").mkdir(parents=True, exist_ok=True)
    (pkg / "package.xml").write_text(f"<package><name>{package}</name></package>\n")
    urdf = pkg / "urdf" / f"{name}.urdf"
    urdf.write_text(f'<?xml version="1.0"?>\n<robot name="{name}">\n' + "\n".join(links + joints) + "\n</robot>\n")
    return urdf


def fold(n: int, samples: int = 200, depth: float = 2.9, duration: float = 5.0) -> tuple[np.ndarray, np.ndarray]:
    """A movement that folds the arm onto itself: the pitch joints go from 0 to ``±depth`` rad and back
    in ``duration`` s (within the generated arms' velocity limits at the defaults)."""
    t = np.linspace(0.0, duration, samples)
    q = np.zeros((samples, n))
    s = np.sin(np.pi * t / duration)
    for i in range(n):
        if i % 3:
            q[:, i] = (depth if i % 2 else -depth) * s
    return t, q
