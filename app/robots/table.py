"""The table-tennis table as a scene asset (trimesh meshes), placed relative to the robot.

Dimensions are the regulation table of the paper: 2.76 x 1.525 m, 0.76 m
high, net 0.1525 m high with 0.1525 m overhang. The default placement is the
lab's, in the SL world frame the recordings use (origin at the WAM's mounting
face, z up, the arm hanging, the table toward -y): robot-side edge at
y = -1.15 (``dist_to_table``), centred at x = 0, floor at z = -1.67 so the top
is at z = -0.91 [optimpoly ``include/optim/table.h``; facts §7]. The numbers
differ by 5-35 cm between the lab's files, so every one is a parameter.

Usage with viser (the dashboard)::

    from app.robots.table import Table, add_table
    add_table(server.scene, Table.for_mount("lab"))

or add the meshes yourself: ``for name, mesh in Table().meshes().items():
server.scene.add_mesh_trimesh(f"/table/{name}", mesh)``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

__all__ = ["BALL_RADIUS", "Table", "add_table"]

#: Table-tennis ball radius, m [paper; optimpoly constants.h].
BALL_RADIUS = 0.02

_BLUE = (18, 52, 110, 255)
_WHITE = (240, 240, 240, 255)
_NET = (30, 30, 30, 200)
_POST = (20, 20, 20, 255)
_LEG = (55, 55, 60, 255)


@dataclass(frozen=True)
class Table:
    """A table-tennis table and its placement in the robot's world frame.

    Attributes
    ----------
    length, width : float
        Playing surface, m (2.76 x 1.525; the lab code also uses 2.738).
    height : float
        Floor to playing surface, m (0.76).
    top_thickness : float
        Thickness of the top, m (display only).
    net_height, net_overhang : float
        Net height above the surface and overhang beyond each side line, m.
    line_width : float
        Width of the white edge lines, m (regulation 0.02).
    direction : tuple of float
        Unit vector (x, y) in the world's horizontal plane, from the robot
        toward the far end of the table (lab: (0, -1)).
    near_edge : float
        Distance from the robot's world origin to the robot-side table edge,
        along ``direction``, m (lab: 1.15).
    lateral : float
        Offset of the table's centre line to the robot's left of
        ``direction`` (along z x direction), m (lab: 0).
    top_z : float
        Height of the playing surface in the world frame, m (lab: -0.91 =
        floor -1.67 + 0.76).
    """

    length: float = 2.76
    width: float = 1.525
    height: float = 0.76
    top_thickness: float = 0.03
    net_height: float = 0.1525
    net_overhang: float = 0.1525
    line_width: float = 0.02
    direction: tuple[float, float] = (0.0, -1.0)
    near_edge: float = 1.15
    lateral: float = 0.0
    top_z: float = -0.91

    @classmethod
    def for_mount(cls, mount: str = "lab", **overrides: Any) -> Table:
        """Default placement for a WAM mount, with any field overridden.

        ``"lab"`` is the SL world (hanging arm, table toward -y, top 0.91 m
        below the mounting face). ``"upright"`` expresses the same table
        direction in the upright mount frame (toward +x, since
        x_SL = -y_mount and y_SL = -x_mount) and keeps the lab's height of the
        top relative to the shoulder (0.564 m below it), so the top is at
        z = 0.346 - 0.564 = -0.218.
        """
        if mount in ("lab", "sl"):
            table = cls()
        elif mount == "upright":
            table = cls(direction=(1.0, 0.0), top_z=0.346 - (0.91 - 0.346))
        else:
            raise ValueError(f"unknown mount {mount!r}: expected 'lab' or 'upright'")
        return replace(table, **overrides) if overrides else table

    def __post_init__(self) -> None:
        for name in ("length", "width", "height", "top_thickness", "net_height", "line_width"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"Table.{name} must be a positive length in metres, got {value!r}")
        d = np.asarray(self.direction, dtype=float)
        if d.shape != (2,) or not np.all(np.isfinite(d)) or np.linalg.norm(d) == 0:
            raise ValueError(f"Table.direction must be a non-zero (x, y) vector, got {self.direction!r}")

    @property
    def pose(self) -> FloatArray:
        """World-from-table transform (4, 4).

        The table frame has its origin at the centre of the playing surface
        (where the net stands), x along the length away from the robot, y
        across, z up.
        """
        d = np.asarray(self.direction, dtype=float)
        x = np.array([d[0], d[1], 0.0]) / np.linalg.norm(d)
        z = np.array([0.0, 0.0, 1.0])
        y = np.cross(z, x)
        centre = x * (self.near_edge + self.length / 2.0) + y * self.lateral
        pose = np.eye(4)
        pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, y, z
        pose[:3, 3] = centre + z * self.top_z
        return pose

    @property
    def floor_z(self) -> float:
        """Floor height in the world frame, m."""
        return self.top_z - self.height

    def corners(self) -> FloatArray:
        """The four corners of the playing surface in the world frame, (4, 3) m.

        Order: near-right, near-left, far-left, far-right (right = -y of the
        table frame).
        """
        hl, hw = self.length / 2.0, self.width / 2.0
        local = np.array([[-hl, -hw, 0, 1], [-hl, hw, 0, 1], [hl, hw, 0, 1], [hl, -hw, 0, 1]])
        return (local @ self.pose.T)[:, :3]

    def meshes(self) -> dict[str, trimesh.Trimesh]:
        """Coloured meshes of the table in the world frame.

        Returns
        -------
        dict of str to trimesh.Trimesh
            ``top``, ``lines``, ``net``, ``posts`` and ``legs``; vertices in
            metres in the robot's world frame, face colours set.
        """
        hl, hw, t = self.length / 2.0, self.width / 2.0, self.top_thickness
        lw, eps = self.line_width, 0.001
        parts: dict[str, list[trimesh.Trimesh]] = {k: [] for k in ("top", "lines", "net", "posts", "legs")}

        def box(group: str, extents: tuple[float, float, float], centre: tuple[float, float, float]) -> None:
            mesh = trimesh.creation.box(extents=extents)
            mesh.apply_translation(centre)
            parts[group].append(mesh)

        box("top", (self.length, self.width, t), (0.0, 0.0, -t / 2.0))
        # white lines: two side lines, two end lines, and the centre line (3 mm, drawn 6 mm)
        box("lines", (self.length, lw, eps), (0.0, hw - lw / 2.0, eps / 2.0))
        box("lines", (self.length, lw, eps), (0.0, -hw + lw / 2.0, eps / 2.0))
        box("lines", (lw, self.width, eps), (hl - lw / 2.0, 0.0, eps / 2.0))
        box("lines", (lw, self.width, eps), (-hl + lw / 2.0, 0.0, eps / 2.0))
        box("lines", (self.length, 0.006, eps), (0.0, 0.0, eps / 2.0))
        # net across the table at its middle, posts beyond the side lines
        span = self.width + 2.0 * self.net_overhang
        box("net", (0.004, span, self.net_height), (0.0, 0.0, self.net_height / 2.0))
        for side in (-1.0, 1.0):
            box("posts", (0.02, 0.02, self.net_height + 0.02), (0.0, side * span / 2.0, (self.net_height + 0.02) / 2.0 - 0.02))
        # legs: four square legs from the floor to the underside of the top
        leg_h = max(self.height - t, 0.01)
        for sx in (-1.0, 1.0):
            for sy in (-1.0, 1.0):
                box("legs", (0.05, 0.05, leg_h), (sx * (hl - 0.25), sy * (hw - 0.15), -t - leg_h / 2.0))

        colours = {"top": _BLUE, "lines": _WHITE, "net": _NET, "posts": _POST, "legs": _LEG}
        pose = self.pose
        out: dict[str, trimesh.Trimesh] = {}
        for name, meshes in parts.items():
            mesh = trimesh.util.concatenate(meshes)
            mesh.apply_transform(pose)
            mesh.visual.face_colors = np.tile(np.array(colours[name], dtype=np.uint8), (len(mesh.faces), 1))
            out[name] = mesh
        return out


def add_table(scene: Any, table: Table | None = None, name: str = "/table") -> list[Any]:
    """Add the table's meshes to a viser scene (``server.scene``).

    Parameters
    ----------
    scene : viser.SceneApi
        ``server.scene`` (or ``client.scene``).
    table : Table, optional
        Geometry and placement; default ``Table.for_mount("lab")``.
    name : str
        Scene node prefix; the parts become ``{name}/top``, ``{name}/net``, ...

    Returns
    -------
    list
        The viser mesh handles (set ``.visible`` to hide the table).
    """
    table = Table.for_mount("lab") if table is None else table
    return [scene.add_mesh_trimesh(f"{name}/{part}", mesh) for part, mesh in table.meshes().items()]
