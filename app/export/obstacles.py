"""The obstacles of the collision and workspace check: table, mount, floor/workspace box, extra boxes.

A :class:`CollisionScene` says what the arm must not touch, in the robot's
world frame (the URDF's root link; the SL world for the WAM's lab mount):

* ``table`` -- the table-tennis table (:class:`app.robots.table.Table`: size
  and placement), or None;
* ``obstacles`` -- any number of :class:`Obstacle` shapes (box, cylinder,
  sphere) with a size and a pose; the default holds the ``mount`` (the plate
  the arm is bolted to);
* ``workspace`` -- a :class:`Workspace` box the arm must stay inside (its
  floor and, where given, walls and ceiling), or None;
* ``allowed_pairs`` -- extra pairs of bodies that may touch (besides the
  adjacent links and what touches in the home posture, see
  :mod:`app.export.bodies`);
* ``margin`` -- a clearance [m] below which bodies count as in contact.

Everything is a plain frozen dataclass with :meth:`CollisionScene.to_dict` /
:meth:`CollisionScene.from_dict` (the ``--scene FILE.json`` of
``lsdp export`` and the Export tab's obstacle editor), validated with errors
that name the field.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray

from app.robots.table import Table

FloatArray = NDArray[np.float64]

__all__ = ["CollisionScene", "Obstacle", "SceneError", "Workspace", "default_scene", "shape_mesh", "table_obstacles"]

SHAPES = ("box", "cylinder", "sphere")
#: The robot.json ``scenes`` value of the table-tennis lab (the WAM's lab mount).
LAB_SCENE = "table-tennis lab"
#: Thickness of the slabs that make the walls of a workspace box, m.
SLAB = 0.2
#: Extent of a slab along an open (unbounded) side of the workspace, m.
OPEN_SPAN = 40.0
_WALLS = ("floor", "ceiling", "wall -x", "wall +x", "wall -y", "wall +y")


class SceneError(ValueError):
    """A collision scene (or its JSON) is malformed; the message names the field."""


def _vector(value: Any, n: int, where: str, *, positive: bool = False, allow_inf: bool = False) -> tuple[float, ...]:
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise SceneError(f"{where}: expected {n} numbers, got {value!r}") from None
    if arr.shape != (n,):
        raise SceneError(f"{where}: expected {n} numbers, got {len(arr)}")
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        raise SceneError(f"{where}: every value must be a finite number, got {list(arr)}")
    if positive and np.any(arr <= 0):
        raise SceneError(f"{where}: every value must be > 0 (metres), got {list(arr)}")
    return tuple(float(v) for v in arr)


def _pose(xyz: tuple[float, ...], rpy: tuple[float, ...]) -> FloatArray:
    """World-from-shape transform from a position [m] and URDF roll-pitch-yaw [rad]."""
    pose = trimesh.transformations.euler_matrix(*rpy, axes="sxyz")
    pose[:3, 3] = xyz
    return pose


@dataclass(frozen=True)
class Obstacle:
    """One fixed obstacle shape in the world frame.

    Attributes
    ----------
    name : str
        Unique name (reported as the body in contact), e.g. ``"mount"``.
    shape : {"box", "cylinder", "sphere"}
    size : tuple of float
        Box: extents (x, y, z); cylinder: (radius, length along its z);
        sphere: (radius,). Metres.
    xyz : tuple of float
        Centre in the world frame, m.
    rpy : tuple of float
        Orientation as URDF roll, pitch, yaw (fixed axes x, y, z), rad.
    """

    name: str
    shape: str = "box"
    size: tuple[float, ...] = (0.1, 0.1, 0.1)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        where = f"obstacle {self.name!r}"
        if not isinstance(self.name, str) or not self.name.strip():
            raise SceneError(f"obstacle name: expected a non-empty string, got {self.name!r}")
        if self.shape not in SHAPES:
            raise SceneError(f"{where}: shape {self.shape!r} unknown, expected one of {SHAPES}")
        n = {"box": 3, "cylinder": 2, "sphere": 1}[self.shape]
        object.__setattr__(self, "size", _vector(self.size, n, f"{where}: size", positive=True))
        object.__setattr__(self, "xyz", _vector(self.xyz, 3, f"{where}: xyz"))
        object.__setattr__(self, "rpy", _vector(self.rpy, 3, f"{where}: rpy"))

    @property
    def pose(self) -> FloatArray:
        """World-from-obstacle transform (4, 4)."""
        return _pose(self.xyz, self.rpy)

    @property
    def thickness(self) -> float:
        """The smallest extent of the shape, m."""
        if self.shape == "box":
            return float(min(self.size))
        if self.shape == "cylinder":
            return float(min(2.0 * self.size[0], self.size[1]))
        return 2.0 * float(self.size[0])

    def mesh(self) -> trimesh.Trimesh:
        """The shape as a convex trimesh in the world frame."""
        return shape_mesh(self.shape, self.size, self.pose)


def shape_mesh(shape: str, size: tuple[float, ...], pose: FloatArray) -> trimesh.Trimesh:
    """A convex trimesh of a URDF-style primitive placed by ``pose`` (4, 4).

    Cylinders get 32 sides, spheres a subdivided icosahedron; both are
    circumscribed (the polygon's flats touch the true radius), so the mesh
    contains the shape it stands for.
    """
    if shape == "box":
        mesh = trimesh.creation.box(extents=size)
    elif shape == "cylinder":
        sections = 32
        radius = size[0] / math.cos(math.pi / sections)
        mesh = trimesh.creation.cylinder(radius=radius, height=size[1], sections=sections)
    elif shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
        # the icosphere's vertices are on the unit sphere: scale so its faces enclose the radius
        centres = mesh.triangles_center
        inner = float(np.min(np.linalg.norm(centres, axis=1)))
        mesh.apply_scale(size[0] / inner)
    else:
        raise SceneError(f"unknown shape {shape!r}, expected one of {SHAPES}")
    mesh.apply_transform(pose)
    return mesh


@dataclass(frozen=True)
class Workspace:
    """An axis-aligned box in the world frame the arm must stay inside.

    Attributes
    ----------
    lower, upper : tuple of float
        Corners (x, y, z), m. ``-inf`` / ``inf`` leave a side open (no wall);
        the default is a floor only.
    """

    lower: tuple[float, float, float] = (-math.inf, -math.inf, -1.67)
    upper: tuple[float, float, float] = (math.inf, math.inf, math.inf)

    def __post_init__(self) -> None:
        lo = _vector(self.lower, 3, "workspace: lower", allow_inf=True)
        hi = _vector(self.upper, 3, "workspace: upper", allow_inf=True)
        for axis, a, b in zip("xyz", lo, hi, strict=True):
            if not a < b:
                raise SceneError(f"workspace: lower {axis} = {a} must be below upper {axis} = {b}")
            if a == math.inf or b == -math.inf:
                raise SceneError(f"workspace: the {axis} range [{a}, {b}] is empty")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def walls(self) -> list[Obstacle]:
        """The box's closed sides as slabs (thickness :data:`SLAB`) just outside it.

        Returns
        -------
        list of Obstacle
            Named ``floor`` (lower z), ``ceiling`` (upper z) and
            ``wall -x`` / ``wall +x`` / ``wall -y`` / ``wall +y``; open sides
            have none.
        """
        lo, hi = np.array(self.lower), np.array(self.upper)
        closed = np.isfinite(lo) & np.isfinite(hi)
        centre = np.zeros(3)
        centre[closed] = (lo[closed] + hi[closed]) / 2.0
        span = np.full(3, OPEN_SPAN)
        span[closed] = hi[closed] - lo[closed] + 2 * SLAB
        out = []
        names = dict(zip(((2, 0), (2, 1), (0, 0), (0, 1), (1, 0), (1, 1)), _WALLS, strict=True))
        for axis in (2, 0, 1):
            for side, bound in ((0, lo[axis]), (1, hi[axis])):
                if not np.isfinite(bound):
                    continue
                xyz = centre.copy()
                xyz[axis] = bound - SLAB / 2.0 if side == 0 else bound + SLAB / 2.0
                size = span.copy()
                size[axis] = SLAB
                out.append(Obstacle(names[(axis, side)], "box", tuple(size), tuple(xyz)))
        return out


def _table_to_dict(table: Table) -> dict[str, Any]:
    data = asdict(table)
    data["direction"] = list(table.direction)
    return data


def _table_from_dict(data: Any) -> Table:
    if not isinstance(data, dict):
        raise SceneError(f"table: expected an object of Table fields or null, got {type(data).__name__}")
    known = {f.name for f in fields(Table)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SceneError(f"table: unknown field(s) {unknown}; known: {sorted(known)}")
    kwargs = dict(data)
    if "direction" in kwargs:
        kwargs["direction"] = _vector(kwargs["direction"], 2, "table: direction")
    for key, value in kwargs.items():
        if key != "direction" and (isinstance(value, bool) or not isinstance(value, (int, float))):
            raise SceneError(f"table: {key} must be a number (metres), got {value!r}")
    try:
        return Table(**kwargs)
    except ValueError as err:
        raise SceneError(f"table: {err}") from None


@dataclass(frozen=True)
class CollisionScene:
    """What the arm and racket must not touch (see the module docstring).

    Attributes
    ----------
    table : Table or None
    obstacles : tuple of Obstacle
    workspace : Workspace or None
    allowed_pairs : tuple of (str, str)
        Body pairs that may touch (link or obstacle names).
    margin : float
        Clearance [m] below which two bodies count as in contact (default 0).
    """

    table: Table | None = None
    obstacles: tuple[Obstacle, ...] = ()
    workspace: Workspace | None = None
    allowed_pairs: tuple[tuple[str, str], ...] = ()
    margin: float = 0.0

    def __post_init__(self) -> None:
        obstacles = tuple(self.obstacles)
        for ob in obstacles:
            if not isinstance(ob, Obstacle):
                raise SceneError(f"obstacles: expected Obstacle objects, got {type(ob).__name__}")
        names = [ob.name for ob in obstacles]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise SceneError(f"obstacles: names must be unique, {dupes} used twice")
        reserved = [n for n in names if n in _WALLS or n.startswith("table ")]
        if reserved:
            raise SceneError(f"obstacles: the names {reserved} are reserved for the table's parts "
                             "and the workspace walls; choose others")
        pairs = []
        for pair in self.allowed_pairs:
            if isinstance(pair, str) or len(pair) != 2 or not all(isinstance(s, str) for s in pair):
                raise SceneError(f"allowed_pairs: expected pairs of two body names, got {pair!r}")
            pairs.append((str(pair[0]), str(pair[1])))
        margin = float(self.margin)
        if not math.isfinite(margin) or margin < 0:
            raise SceneError(f"margin: expected a clearance >= 0 in metres, got {self.margin!r}")
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "allowed_pairs", tuple(pairs))
        object.__setattr__(self, "margin", margin)

    def all_obstacles(self) -> list[Obstacle]:
        """Every obstacle shape: the listed ones, the table's parts, the workspace walls."""
        out = list(self.obstacles)
        if self.table is not None:
            out += table_obstacles(self.table)
        if self.workspace is not None:
            out += self.workspace.walls()
        return out

    def with_obstacle(self, obstacle: Obstacle) -> CollisionScene:
        """A copy with ``obstacle`` added (or replacing the one of the same name)."""
        kept = tuple(ob for ob in self.obstacles if ob.name != obstacle.name)
        return replace(self, obstacles=(*kept, obstacle))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (infinite workspace sides as null)."""
        ws = None
        if self.workspace is not None:
            ws = {k: [None if not math.isfinite(v) else v for v in getattr(self.workspace, k)]
                  for k in ("lower", "upper")}
        return {
            "table": None if self.table is None else _table_to_dict(self.table),
            "obstacles": [{"name": o.name, "shape": o.shape, "size": list(o.size), "xyz": list(o.xyz),
                           "rpy": list(o.rpy)} for o in self.obstacles],
            "workspace": ws,
            "allowed_pairs": [list(p) for p in self.allowed_pairs],
            "margin": self.margin,
        }

    @classmethod
    def from_dict(cls, data: Any, *, base: CollisionScene | None = None) -> CollisionScene:
        """Build from a dict; keys missing from ``data`` keep ``base``'s values (default: empty scene).

        Raises
        ------
        SceneError
            Naming the field that is wrong.
        """
        if not isinstance(data, dict):
            raise SceneError(f"scene: expected a JSON object, got {type(data).__name__}")
        known = {"table", "obstacles", "workspace", "allowed_pairs", "margin"}
        unknown = sorted(set(data) - known)
        if unknown:
            raise SceneError(f"scene: unknown key(s) {unknown}; known: {sorted(known)}")
        base = base or cls()
        kwargs: dict[str, Any] = {}
        if "table" in data:
            kwargs["table"] = None if data["table"] is None else _table_from_dict(data["table"])
        if "obstacles" in data:
            items = data["obstacles"]
            if not isinstance(items, list):
                raise SceneError("obstacles: expected a list of objects")
            obs = []
            for i, item in enumerate(items):
                if not isinstance(item, dict) or "name" not in item:
                    raise SceneError(f"obstacles[{i}]: expected an object with at least 'name'")
                extra = sorted(set(item) - {"name", "shape", "size", "xyz", "rpy"})
                if extra:
                    raise SceneError(f"obstacles[{i}]: unknown key(s) {extra}")
                obs.append(Obstacle(**item))
            kwargs["obstacles"] = tuple(obs)
        if "workspace" in data:
            ws = data["workspace"]
            if ws is None:
                kwargs["workspace"] = None
            elif not isinstance(ws, dict) or set(ws) - {"lower", "upper"}:
                raise SceneError("workspace: expected null or an object with 'lower' and 'upper' (x, y, z)")
            else:
                def side(key: str, default: float) -> tuple[float, ...]:
                    values = ws.get(key, [None] * 3)
                    if not isinstance(values, list) or len(values) != 3:
                        raise SceneError(f"workspace: {key} must be a list of 3 numbers or nulls")
                    return tuple(default if v is None else v for v in values)

                kwargs["workspace"] = Workspace(side("lower", -math.inf), side("upper", math.inf))
        if "allowed_pairs" in data:
            pairs = data["allowed_pairs"]
            if not isinstance(pairs, list):
                raise SceneError("allowed_pairs: expected a list of [body, body] pairs")
            kwargs["allowed_pairs"] = tuple(tuple(p) if isinstance(p, list) else p for p in pairs)
        if "margin" in data:
            value = data["margin"]
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise SceneError(f"margin: expected a number of metres, got {value!r}")
            kwargs["margin"] = value
        return replace(base, **kwargs)


def table_obstacles(table: Table) -> list[Obstacle]:
    """The table as obstacle boxes: top, net, posts and legs (not the painted lines).

    The boxes are the ones :meth:`Table.meshes` draws, recovered as its
    connected parts, so the check and the 3D view show the same table.
    """
    out = []
    pose = table.pose
    to_table = np.linalg.inv(pose)
    rpy = tuple(trimesh.transformations.euler_from_matrix(pose[:3, :3], axes="sxyz"))
    for part, mesh in table.meshes().items():
        if part == "lines":
            continue
        pieces = mesh.split(only_watertight=False)
        for i, piece in enumerate(pieces):
            # every part is a box aligned with the table frame: its bounds there give it back
            local = piece.vertices @ to_table[:3, :3].T + to_table[:3, 3]
            lo, hi = local.min(axis=0), local.max(axis=0)
            centre = pose[:3, :3] @ ((lo + hi) / 2.0) + pose[:3, 3]
            name = f"table {part}" if len(pieces) == 1 else f"table {part} {i + 1}"
            out.append(Obstacle(name, "box", tuple(hi - lo), tuple(centre), rpy))
    return out


def default_scene(robot: Any) -> CollisionScene:
    """The default obstacles for a robot.

    * A mount whose robot.json ``scenes`` entry is ``"table-tennis lab"``
      (:data:`LAB_SCENE`; the WAM's ``lab`` mount, the SL world frame): the
      table (:meth:`Table.for_mount`), the mount plate above the mounting
      face (0.5 x 0.4 x 0.03 m, as drawn by the screenshot) and the floor at
      the table's floor.
    * Any other robot and mount (the upright WAM, a robot of
      ``lsdp robot add``, an ad-hoc ``--urdf`` arm): a mount plate under the
      URDF's root and the floor beneath it; no table.
    * A robot.json ``scenes`` entry naming a file (``{"base": "scene.json"}``,
      beside the robot.json, in the ``--scene`` format of
      :meth:`CollisionScene.from_dict`) adds to / overrides that: a lab's
      table, walls, fixtures.

    Raises
    ------
    SceneError
        When the robot's scene file is missing or malformed (naming it).
    """
    mount = getattr(robot, "mount", None)
    plate = (0.5, 0.4, 0.03)
    info = getattr(robot, "info", None) or {}
    scenes = info.get("scenes") if isinstance(info.get("scenes"), dict) else {}
    scene_file = scenes.get(mount)
    if scene_file == LAB_SCENE and mount in ("lab", "upright"):
        scene_file = None
        table = Table.for_mount(mount)
        z = plate[2] / 2.0 if mount == "lab" else -plate[2] / 2.0
        scene = CollisionScene(
            table=table,
            obstacles=(Obstacle("mount", "box", plate, (0.0, 0.0, z)),),
            workspace=Workspace(lower=(-math.inf, -math.inf, table.floor_z)),
        )
    else:
        scene = CollisionScene(
            obstacles=(Obstacle("mount", "box", plate, (0.0, 0.0, -plate[2] / 2.0)),),
            workspace=Workspace(lower=(-math.inf, -math.inf, -plate[2])),
        )
    if scene_file:
        path = Path(robot.urdf_path).parent / str(scene_file)
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
            raise SceneError(f"{path}: the robot's scene for mount {mount!r} cannot be read ({err})") from None
        try:
            scene = CollisionScene.from_dict(data, base=scene)
        except SceneError as err:
            raise SceneError(f"{path}: {err}") from None
    return scene
