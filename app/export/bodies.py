"""The arm's collision bodies, read from the URDF's ``<collision>`` elements.

A *body* is a set of links joined by fixed joints (they move as one: for the
WAM, ``link7`` carries the tool plate, the racket and the ball holder). Each
body has convex pieces (one per ``<collision>`` element: box, cylinder,
sphere, or a mesh file) expressed in the frame of its first link, a bounding
sphere (for the speed bound of the sampling) and a thickness (the smallest
extent of its thinnest piece).

Which pairs are checked against each other (self-collision): every pair of
bodies except

* *adjacent* ones: a body and its parent body, also across a body that is
  only a change of axes (the joint into it and the joint out of it sit at the
  same point, like the WAM's ``link2`` between J2 and J3 and ``link6``
  between J6 and J7) or that has no collision geometry;
* pairs in contact in the robot's home posture (an artefact of the shapes,
  not a collision the real arm can have; they are listed in the report);
* pairs named in the scene's ``allowed_pairs``.

Nothing here is WAM-specific: any ``--urdf`` arm gets its bodies from its own
collision geometry (or, where a link has none, no body for it).
"""

from __future__ import annotations

import os
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
import yourdfpy
from numpy.typing import NDArray

from app.export.obstacles import shape_mesh
from app.robots.kinematics import compile_chain

FloatArray = NDArray[np.float64]

__all__ = ["Body", "RobotBodies", "robot_bodies"]

#: Joint-origin translations shorter than this are "at the same point", m.
_ZERO_LENGTH = 1e-9


@dataclass(frozen=True)
class Body:
    """One rigid collision body of the arm.

    Attributes
    ----------
    name : str
        The body's first link (nearest the root).
    links : tuple of str
        All links of the body (joined by fixed joints).
    pieces : tuple of (str, trimesh.Trimesh)
        ``(link, mesh)`` per collision element, vertices in the body frame, m.
    centre : ndarray, shape (3,)
        Centre of a sphere around all pieces, body frame, m.
    radius : float
        Its radius, m.
    thickness : float
        Smallest extent of the thinnest piece, m.
    moving : bool
        False for the body fixed to the root (it never moves).
    """

    name: str
    links: tuple[str, ...]
    pieces: tuple[tuple[str, trimesh.Trimesh], ...]
    centre: FloatArray
    radius: float
    thickness: float
    moving: bool


@dataclass(frozen=True)
class RobotBodies:
    """The collision model of a robot.

    Attributes
    ----------
    bodies : tuple of Body
        Bodies with collision geometry, root first.
    adjacent : frozenset of frozenset
        Body-name pairs excluded as kinematic neighbours.
    parent_link : dict of str to str
        Every link -> its body's name.
    """

    bodies: tuple[Body, ...]
    adjacent: frozenset[frozenset[str]]
    parent_link: dict[str, str]

    def body(self, name: str) -> Body:
        for body in self.bodies:
            if body.name == name:
                return body
        raise KeyError(name)

    def transforms(self, robot: Any, q: FloatArray) -> FloatArray:
        """World-from-body transforms over a trajectory.

        Parameters
        ----------
        robot : app.robots.Robot
        q : ndarray, shape (N, n)
            Joint values in the robot's joint order, rad.

        Returns
        -------
        ndarray, shape (B, N, 4, 4)
            One stack per body of :attr:`bodies`.
        """
        cfg = robot.urdf_cfg(np.asarray(q, dtype=np.float64).reshape(-1, robot.n_joints))
        chains = _chains(robot)
        return np.stack([chains[b.name].transforms(cfg) for b in self.bodies])


_CHAINS: weakref.WeakKeyDictionary[Any, dict[str, Any]] = weakref.WeakKeyDictionary()
_BODIES: weakref.WeakKeyDictionary[Any, RobotBodies] = weakref.WeakKeyDictionary()


def _chains(robot: Any) -> dict[str, Any]:
    chains = _CHAINS.get(robot)
    if chains is None:
        chains = {}
        _CHAINS[robot] = chains
        for link in robot.urdf.robot.links:
            chains[link.name] = compile_chain(robot.urdf, link.name)
    return chains


def _origin(element: Any) -> FloatArray:
    origin = getattr(element, "origin", None)
    return np.eye(4) if origin is None else np.asarray(origin, dtype=np.float64)


def _piece(robot: Any, link: str, collision: Any) -> tuple[trimesh.Trimesh, float]:
    """A collision element as a trimesh in its link's frame, and its thickness (m)."""
    geometry = collision.geometry
    pose = _origin(collision)
    where = f"{robot.urdf_path}: link {link!r} collision"
    if geometry is None:
        raise ValueError(f"{where} has no geometry")
    if geometry.box is not None:
        size = tuple(float(s) for s in np.asarray(geometry.box.size).reshape(3))
        return shape_mesh("box", size, pose), min(size)
    if geometry.cylinder is not None:
        r, length = float(geometry.cylinder.radius), float(geometry.cylinder.length)
        return shape_mesh("cylinder", (r, length), pose), min(2 * r, length)
    if geometry.sphere is not None:
        r = float(geometry.sphere.radius)
        return shape_mesh("sphere", (r,), pose), 2 * r
    if geometry.mesh is not None:
        filename = yourdfpy.filename_handler_magic(geometry.mesh.filename, dir=str(robot.urdf_path.parent))
        if not os.path.isfile(filename):
            raise ValueError(f"{where} mesh {geometry.mesh.filename!r} not found")
        try:
            mesh = trimesh.load(filename, force="mesh")
        except Exception as err:  # trimesh raises assorted types for bad files
            raise ValueError(f"{where} mesh {geometry.mesh.filename!r} cannot be read ({err})") from None
        scale = geometry.mesh.scale
        if scale is not None:
            mesh.apply_scale(np.broadcast_to(np.asarray(scale, dtype=float), (3,)))
        mesh.apply_transform(pose)
        thickness = float(np.min(mesh.bounding_box_oriented.primitive.extents))
        return mesh, thickness
    raise ValueError(f"{where} has an empty <geometry>")


def robot_bodies(robot: Any) -> RobotBodies:
    """The collision bodies of ``robot`` (cached per Robot object).

    Raises
    ------
    ValueError
        When the URDF has no ``<collision>`` element on any moving link (the
        check cannot be made; the message says so), or a mesh cannot be read.
    """
    cached = _BODIES.get(robot)
    if cached is not None:
        return cached
    urdf = robot.urdf.robot
    joint_into = {j.child: j for j in urdf.joints}
    root = robot.urdf.base_link

    # links joined by fixed joints -> one body, named after its first link
    def body_of(link: str) -> str:
        while link in joint_into and joint_into[link].type == "fixed":
            link = joint_into[link].parent
        return link

    members: dict[str, list[str]] = {}
    for link in urdf.links:  # file order; bodies ordered root first below
        members.setdefault(body_of(link.name), []).append(link.name)
    chains = _chains(robot)
    home_cfg = robot.urdf_cfg(np.asarray(robot.home, dtype=float).reshape(1, -1))

    links_by_name = {link.name: link for link in urdf.links}
    bodies: list[Body] = []
    for name in _root_first(members, joint_into, root):
        body_pose_inv = np.linalg.inv(chains[name].transforms(home_cfg)[0])
        pieces, thick = [], []
        for link in members[name]:
            rel = body_pose_inv @ chains[link].transforms(home_cfg)[0]  # constant: fixed joints
            for collision in links_by_name[link].collisions:
                mesh, t = _piece(robot, link, collision)
                mesh.apply_transform(rel)
                pieces.append((link, mesh))
                thick.append(t)
        if not pieces:
            continue
        vertices = np.vstack([m.vertices for _, m in pieces])
        lo, hi = vertices.min(axis=0), vertices.max(axis=0)
        centre = (lo + hi) / 2.0
        radius = float(np.max(np.linalg.norm(vertices - centre, axis=1)))
        bodies.append(Body(name, tuple(members[name]), tuple(pieces), centre, radius, float(min(thick)),
                           moving=name != body_of(root)))
    if not any(b.moving for b in bodies):
        raise ValueError(f"{robot.urdf_path}: the URDF has no <collision> geometry on a moving link; "
                         "the collision check needs it (add <collision> elements)")
    names = {b.name for b in bodies}
    adjacent = _adjacent_pairs(robot, members, joint_into, body_of, names)
    parent_link = {link: body for body, links in members.items() for link in links}
    result = RobotBodies(tuple(bodies), adjacent, parent_link)
    _BODIES[robot] = result
    return result


def _root_first(members: dict[str, list[str]], joint_into: dict[str, Any], root: str) -> list[str]:
    def depth(name: str) -> int:
        d = 0
        while name in joint_into:
            name = joint_into[name].parent
            d += 1
        return d

    return sorted(members, key=lambda n: (depth(n), list(members).index(n)))


def _adjacent_pairs(robot: Any, members: dict[str, list[str]], joint_into: dict[str, Any],
                    body_of: Any, with_geometry: set[str]) -> frozenset[frozenset[str]]:
    """Body pairs that are kinematic neighbours (see the module docstring)."""
    parent_body: dict[str, str] = {}
    for name in members:
        if name in joint_into:
            parent_body[name] = body_of(joint_into[name].parent)
    children: dict[str, list[str]] = {}
    for child, parent in parent_body.items():
        children.setdefault(parent, []).append(child)

    def is_pass_through(name: str) -> bool:
        """No geometry, or the joint into it and every joint out of it meet at one point."""
        if name not in with_geometry:
            return True
        outs = [joint_into[c] for c in children.get(name, [])]
        if not outs or name not in joint_into:
            return False
        # joints out of the body are expressed in one of its links' frames; a fixed
        # offset between its links counts as length too
        for joint in outs:
            offset = np.linalg.norm(_origin(joint)[:3, 3])
            if joint.parent != name:
                offset += 1.0  # leaves from a fixed-attached link: not a pure axis change
            if offset > _ZERO_LENGTH:
                return False
        return True

    pairs: set[frozenset[str]] = set()
    for child, parent in parent_body.items():
        pairs.add(frozenset((child, parent)))
        # walk up across pass-through bodies
        up = parent
        while is_pass_through(up) and up in parent_body:
            up = parent_body[up]
            pairs.add(frozenset((child, up)))
    return frozenset(p for p in pairs if len(p) == 2)
