"""Collision and workspace check of a primitive along its whole movement.

The arm's and racket's collision geometry (from the URDF,
:mod:`app.export.bodies`) is checked against the mount, the table, the
floor / workspace box and any configured obstacle (:mod:`app.export.obstacles`),
and against itself (the body pairs that cannot touch on the real arm). All
geometric queries are FCL's, through :class:`trimesh.collision.CollisionManager`
(signed distances: negative inside, by GJK/EPA on the convex pieces).

Sampling
--------
Nothing may pass between two samples. Over a time step, a body's points
move at most ``|Δc| + θ·r`` (c the centre of the body's bounding sphere, r its
radius, θ the rotation angle of the step), and two bodies approach each other
at most by the same bound of the motion of one *relative to the other*
(computed from the forward kinematics, so two links turning together
count as still). The check therefore

1. sets the time grid so that within one step no body pair moves relative to
   each other by more than ``δ = ½ · the smaller thickness of the two``
   (from the top Cartesian speed of the collision geometry, measured on a
   first grid, and checked again on the final grid), and
2. on that grid, queries each pair at a sample, then jumps ahead by as many
   samples as the pair's relative motion allows: ``max(clearance, δ)``
   (conservative advancement). Where two bodies are far apart, few queries
   are needed; where they are close, every grid step is checked.

The first contact of each pair is located to one grid step by bisection.

Report
------
:class:`CollisionReport`: ``ok``, the first contact (time, the two bodies,
the deepest penetration of that contact), every contact interval per pair,
the minimum clearance over the movement with its time and bodies, and every
body pair left out of the check with its reason (adjacent, in contact in the
given home posture, in contact in nearly every sampled posture, allowed by
the scene: :mod:`app.export.acm`). No pair is left out silently.
"""

from __future__ import annotations

import math
import threading
import time
import weakref
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from trimesh.collision import CollisionManager

from app.core.model.primitive import Primitive
from app.export.acm import SkippedPair, matrix_of
from app.export.bodies import Body, RobotBodies, robot_bodies
from app.export.obstacles import CollisionScene, Obstacle, default_scene

FloatArray = NDArray[np.float64]

__all__ = ["Contact", "CollisionReport", "check_collisions", "check_trajectory"]

#: Samples of the first grid on which the top speed is measured.
_FIRST_GRID = 2001
#: Safety factor on the measured speed when the fine grid is set.
_SPEED_FACTOR = 1.25
#: Upper bound on the fine grid (a movement faster than that is reported as such).
MAX_SAMPLES = 400_000


@dataclass(frozen=True)
class Contact:
    """One contact interval of a pair of bodies.

    Attributes
    ----------
    bodies : tuple of str
        The two bodies (link names, or obstacle names like ``"mount"``,
        ``"table top"``, ``"floor"``), the arm's first.
    time : float
        First time of contact [s] (to one grid step).
    end : float
        Last sampled time still in contact [s].
    depth : float
        Deepest penetration over the interval, m (>= 0).
    time_of_deepest : float
        When it is reached [s].
    """

    bodies: tuple[str, str]
    time: float
    end: float
    depth: float
    time_of_deepest: float

    def __str__(self) -> str:
        return (f"{self.bodies[0]} hits {self.bodies[1]} at t = {self.time:.3f} s "
                f"(penetration {self.depth * 1000:.1f} mm at t = {self.time_of_deepest:.3f} s, "
                f"in contact until {self.end:.3f} s)")


@dataclass(frozen=True)
class CollisionReport:
    """Result of :func:`check_collisions`.

    Attributes
    ----------
    ok : bool
        No contact (clearance above the scene's margin everywhere).
    contacts : list of Contact
        All contact intervals, ordered by time.
    min_clearance : float
        Smallest signed distance over the movement and all checked pairs, m
        (negative: the deepest penetration).
    min_clearance_time : float
    min_clearance_bodies : tuple of str
    n_samples : int
        Points of the time grid.
    step : float
        Grid step [s].
    n_queries : int
        FCL distance queries made.
    pairs_checked : int
    skipped_pairs : tuple of SkippedPair
        Every body pair left out of the check, with its reason
        (:class:`app.export.acm.SkippedPair`).
    seconds : float
        Wall time of the check.
    """

    ok: bool
    contacts: list[Contact] = field(default_factory=list)
    min_clearance: float = math.inf
    min_clearance_time: float = math.nan
    min_clearance_bodies: tuple[str, ...] = ()
    n_samples: int = 0
    step: float = math.nan
    n_queries: int = 0
    pairs_checked: int = 0
    skipped_pairs: tuple[SkippedPair, ...] = ()
    seconds: float = 0.0

    @property
    def excluded_at_home(self) -> tuple[tuple[str, str], ...]:
        """The left-out pairs in contact in the home posture (reason ``default``)."""
        return tuple(p.bodies for p in self.skipped_pairs if p.reason == "default")

    def skipped_lines(self) -> list[str]:
        """The left-out pairs grouped by reason: ``not checked (adjacent): link1 - link2, ...``."""
        groups: dict[str, list[SkippedPair]] = {}
        for p in self.skipped_pairs:
            groups.setdefault(p.reason, []).append(p)
        out = []
        for reason, pairs in groups.items():
            details = sorted({p.detail for p in pairs if p.detail})
            why = f"{reason}: {details[0]}" if len(details) == 1 else reason
            out.append(f"{len(pairs)} pair(s) not checked ({why}): "
                       + ", ".join(f"{p.bodies[0]} - {p.bodies[1]}" for p in pairs))
        return out

    def __bool__(self) -> bool:
        return self.ok

    @property
    def first_contact(self) -> Contact | None:
        return self.contacts[0] if self.contacts else None

    def summary(self) -> str:
        """One line: the first contact or the clearance."""
        if not self.ok:
            return f"COLLISION {self.contacts[0]}"
        return f"collision-free, {self.clearance_text()}"

    def clearance_text(self) -> str:
        """``minimum clearance 29.2 mm (link6 - link4 at t = 0.509 s)``."""
        if not math.isfinite(self.min_clearance):
            return "nothing to check"
        a, b = (self.min_clearance_bodies + ("?", "?"))[:2]
        return (f"minimum clearance {self.min_clearance * 1000:.1f} mm "
                f"({a} - {b} at t = {self.min_clearance_time:.3f} s)")

    def colliding_bodies(self, t: float) -> set[str]:
        """Names of the bodies in contact at time ``t`` [s] (for the 3D view)."""
        out: set[str] = set()
        for c in self.contacts:
            if c.time <= t <= c.end:
                out.update(c.bodies)
        return out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the model file's export note, the dashboard)."""
        return {
            "ok": self.ok,
            "contacts": [{"bodies": list(c.bodies), "time": c.time, "end": c.end, "depth": c.depth,
                          "time_of_deepest": c.time_of_deepest} for c in self.contacts],
            "min_clearance": self.min_clearance if math.isfinite(self.min_clearance) else None,
            "min_clearance_time": self.min_clearance_time if math.isfinite(self.min_clearance_time) else None,
            "min_clearance_bodies": list(self.min_clearance_bodies),
            "n_samples": self.n_samples,
            "step": self.step,
            "pairs_checked": self.pairs_checked,
            "skipped_pairs": [p.to_dict() for p in self.skipped_pairs],
        }


# ----------------------------------------------------------------------------- geometry


def _manager(items: list[tuple[str, Any]]) -> CollisionManager:
    manager = CollisionManager()
    for name, mesh in items:
        manager.add_object(name, mesh)
    return manager


@dataclass
class _Side:
    """One side of a checked pair: a body of the arm (moving) or the obstacles (fixed)."""

    label: str
    manager: CollisionManager
    objects: list[str]  # object names in the manager
    body_index: int  # index into the body stack, -1 for obstacles
    thickness: float
    current: int = -1  # grid index the manager's transforms are set to

    def move_to(self, k: int, transforms: FloatArray) -> None:
        if self.body_index < 0 or self.current == k:
            return
        pose = transforms[self.body_index, k]
        for name in self.objects:
            self.manager.set_transform(name, pose)
        self.current = k


def _piece_name(body: Body, i: int) -> str:
    return f"{body.pieces[i][0]}#{i}"


def _link_of(name: str) -> str:
    return name.rsplit("#", 1)[0]


def _step_motion(rel: FloatArray, centre: FloatArray, radius: float) -> FloatArray:
    """Bound on how far any point of a body moves per step, from its transforms.

    Parameters
    ----------
    rel : ndarray, shape (N, 4, 4)
        The body's transforms in the frame it is measured against.
    centre, radius
        Its bounding sphere in its own frame.

    Returns
    -------
    ndarray, shape (N - 1,)
        ``|Δc| + θ·r`` per step, m; θ is the angle of ``R_{k+1} R_kᵀ``, whose
        trace is the element-wise sum of ``R_{k+1} * R_k``.
    """
    r = rel[:, :3, :3]
    c = r @ centre + rel[:, :3, 3]
    dc = np.linalg.norm(np.diff(c, axis=0), axis=1)
    cos = (np.sum(r[1:] * r[:-1], axis=(1, 2)) - 1.0) / 2.0
    return dc + np.arccos(np.clip(cos, -1.0, 1.0)) * radius


def _pair_motion(ta: FloatArray | None, tb: FloatArray, a: Body | None, b: Body) -> FloatArray:
    """Per-step bound on the relative motion of two bodies (a None: the fixed world)."""
    if ta is None:
        return _step_motion(tb, b.centre, b.radius)
    b_in_a = _step_motion(_relative(ta, tb), b.centre, b.radius)
    a_in_b = _step_motion(_relative(tb, ta), a.centre, a.radius)  # type: ignore[union-attr]
    return np.minimum(b_in_a, a_in_b)


def _relative(ta: FloatArray, tb: FloatArray) -> FloatArray:
    """``inv(ta) @ tb`` for stacks of rigid transforms (N, 4, 4)."""
    rt = np.swapaxes(ta[:, :3, :3], 1, 2)
    out = np.zeros_like(tb)
    out[:, :3, :3] = rt @ tb[:, :3, :3]
    out[:, :3, 3] = (rt @ (tb[:, :3, 3] - ta[:, :3, 3])[:, :, None])[:, :, 0]
    out[:, 3, 3] = 1.0
    return out


# ----------------------------------------------------------------------------- the check


def check_collisions(
    primitive: Primitive,
    robot: Any,
    scene: CollisionScene | None = None,
    *,
    demo: int = 0,
    joint_order: Any = None,
) -> CollisionReport:
    """Check a primitive's movement for collisions (see the module docstring).

    Parameters
    ----------
    primitive : Primitive
        Evaluated over ``[t_start, t_end]``.
    robot : app.robots.Robot
        The arm (its URDF's collision geometry).
    scene : CollisionScene, optional
        Obstacles; default :func:`app.export.obstacles.default_scene`.
    demo : int
        Demonstration of a cLSDP primitive.
    joint_order : array of int, optional
        Column indices putting the primitive's joints into the robot's order
        (default: :meth:`Robot.column_order` of the primitive's names, or the
        robot's order when the names are not the robot's).

    Returns
    -------
    CollisionReport
    """
    if joint_order is None:
        try:
            joint_order = robot.column_order(primitive.joint_names, "primitive")
        except ValueError:
            robot.check_joint_count(primitive.n_joints, "primitive")
            joint_order = np.arange(primitive.n_joints)

    def q_at(t: FloatArray) -> FloatArray:
        return primitive.evaluate(t, 0, demo)[:, joint_order]

    return check_trajectory(q_at, primitive.t_start, primitive.t_end, robot, scene)


def check_trajectory(
    q_at: Any,
    t_start: float,
    t_end: float,
    robot: Any,
    scene: CollisionScene | None = None,
) -> CollisionReport:
    """Check a movement given as a function of time for collisions.

    Parameters
    ----------
    q_at : callable
        ``q_at(t)`` -> joint values (N, n) in the robot's order [rad] for
        times t (N,) [s].
    t_start, t_end : float
        The time domain [s].
    robot : app.robots.Robot
    scene : CollisionScene, optional

    Returns
    -------
    CollisionReport
    """
    started = time.perf_counter()
    scene = default_scene(robot) if scene is None else scene
    prepared = _prepare(robot, scene)
    with prepared.lock:
        report = _run(prepared, q_at, float(t_start), float(t_end), robot, scene.margin)
    return replace(report, seconds=time.perf_counter() - started)


@dataclass
class _Prepared:
    """The FCL managers and checked pairs of one (robot, scene), reused across checks."""

    model: RobotBodies
    pairs: list[tuple[_Side, _Side]]
    skipped: tuple[SkippedPair, ...]
    lock: threading.Lock


_PREPARED: weakref.WeakKeyDictionary[Any, dict[CollisionScene, _Prepared]] = weakref.WeakKeyDictionary()
_PREPARE_LOCK = threading.Lock()


def _prepare(robot: Any, scene: CollisionScene) -> _Prepared:
    with _PREPARE_LOCK:
        per_robot = _PREPARED.setdefault(robot, {})
        prepared = per_robot.get(scene)
        if prepared is None:
            model = robot_bodies(robot)
            sides = []
            for i, body in enumerate(model.bodies):
                names = [_piece_name(body, j) for j in range(len(body.pieces))]
                manager = _manager([(n, m) for n, (_, m) in zip(names, body.pieces, strict=True)])
                sides.append(_Side(body.name, manager, names, i, body.thickness))
            allowed = {frozenset(p) for p in scene.allowed_pairs}
            matrix = matrix_of(robot)
            skipped = [p for p in matrix.skipped if p.reason != "allowed by the scene"]
            known = {frozenset(p.bodies) for p in skipped}
            bodies = {b.name for b in model.bodies if b.moving}
            skipped += [SkippedPair(tuple(sorted(k)), "allowed by the scene")  # type: ignore[arg-type]
                        for k in sorted(allowed, key=sorted) if k not in known and len(k) == 2 and k & bodies]
            left_out = {frozenset(p.bodies) for p in skipped}
            pairs = _pairs(model, sides, scene.all_obstacles(), allowed, left_out)
            prepared = _Prepared(model, pairs, tuple(skipped), threading.Lock())
            if len(per_robot) > 8:  # a few scenes per robot (the dashboard edits obstacles)
                per_robot.pop(next(iter(per_robot)))
            per_robot[scene] = prepared
        return prepared


def _run(prepared: _Prepared, q_at: Any, t0: float, t1: float, robot: Any, margin: float) -> CollisionReport:
    model, pairs = prepared.model, prepared.pairs
    bodies = model.bodies
    for a, b in pairs:
        a.current = b.current = -1

    def motions(tf: FloatArray) -> list[FloatArray]:
        out = []
        for a, b in pairs:
            ta = None if a.body_index < 0 else tf[a.body_index]
            body_a = None if a.body_index < 0 else bodies[a.body_index]
            out.append(_pair_motion(ta, tf[b.body_index], body_a, bodies[b.body_index]))
        return out

    # ---- the grid: from the top speed on a first grid, checked again on the final one
    n = _FIRST_GRID
    tgrid = np.linspace(t0, t1, n)
    tf = model.transforms(robot, q_at(tgrid))
    mot = motions(tf)
    for _ in range(4):
        worst = max((float(np.max(m)) / (0.5 * min(a.thickness, b.thickness))
                     for m, (a, b) in zip(mot, pairs, strict=True)), default=0.0)
        if worst <= 1.0 or n >= MAX_SAMPLES:
            break
        n = min(MAX_SAMPLES, int(math.ceil((n - 1) * worst * _SPEED_FACTOR)) + 1)
        tgrid = np.linspace(t0, t1, n)
        tf = model.transforms(robot, q_at(tgrid))
        mot = motions(tf)

    # ---- conservative advancement per pair
    queries = 0
    contacts: list[Contact] = []
    best: tuple[float, float, tuple[str, ...]] = (math.inf, math.nan, ())
    for (a, b), m in zip(pairs, mot, strict=True):
        cum = np.concatenate([[0.0], np.cumsum(m)])
        delta = 0.5 * min(a.thickness, b.thickness)

        def distance(k: int, a: _Side = a, b: _Side = b) -> tuple[float, tuple[str, str]]:
            nonlocal queries
            a.move_to(k, tf)
            b.move_to(k, tf)
            queries += 1
            d, names = b.manager.min_distance_other(a.manager, return_names=True)
            return float(d), (_link_of(names[0]), _link_of(names[1]))

        k, last_free = 0, -1
        episode: list[Any] | None = None  # [start, end, depth, time of deepest, names]
        while True:
            d, names = distance(k)
            if d < best[0]:
                best = (d, float(tgrid[k]), names)
            if d <= margin:
                if episode is None:
                    first = k
                    if last_free >= 0 and k - last_free > 1:  # bisect to the first contact
                        lo, hi = last_free, k
                        while hi - lo > 1:
                            mid = (lo + hi) // 2
                            dm, nm = distance(mid)
                            if dm <= margin:
                                hi, names = mid, nm
                            else:
                                lo = mid
                        first = hi
                    episode = [float(tgrid[first]), float(tgrid[k]), margin - d, float(tgrid[k]), names]
                else:
                    episode[1] = float(tgrid[k])
                    if margin - d > episode[2]:
                        episode[2], episode[3] = margin - d, float(tgrid[k])
                # separating needs at least the penetration depth of relative motion
                step = max(0.5 * (margin - d), delta)
            else:
                if episode is not None:
                    contacts.append(Contact(episode[4], episode[0], episode[1], max(episode[2], 0.0), episode[3]))
                    episode = None
                last_free = k
                step = max(d - margin, delta)
            if k == n - 1:
                break
            k_next = int(np.searchsorted(cum, cum[k] + step, side="right")) - 1
            k = min(max(k_next, k + 1), n - 1)
        if episode is not None:
            contacts.append(Contact(episode[4], episode[0], episode[1], max(episode[2], 0.0), episode[3]))
    contacts.sort(key=lambda c: (c.time, -c.depth))
    return CollisionReport(
        ok=not contacts,
        contacts=contacts,
        min_clearance=best[0],
        min_clearance_time=best[1],
        min_clearance_bodies=tuple(best[2]),
        n_samples=n,
        step=(t1 - t0) / (n - 1),
        n_queries=queries,
        pairs_checked=len(pairs),
        skipped_pairs=prepared.skipped,
    )


def _pairs(model: RobotBodies, sides: list[_Side], obstacles: list[Obstacle],
           allowed: set[frozenset[str]], left_out: set[frozenset[str]]) -> list[tuple[_Side, _Side]]:
    """The checked pairs: body-body (not left out by the matrix) and body-obstacles (not allowed).

    Bodies that share the same allowed obstacles share one obstacle manager.
    """
    bodies = model.bodies
    out: list[tuple[_Side, _Side]] = []
    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            b = bodies[j]
            key = frozenset((a.name, b.name))
            if (a.moving or b.moving) and key not in left_out:
                out.append((sides[i], sides[j]))
    shared: dict[tuple[str, ...], _Side] = {}
    for i, body in enumerate(bodies):
        if not body.moving:
            continue
        kept = tuple(ob for ob in obstacles
                     if not any(frozenset((link, ob.name)) in allowed for link in body.links))
        if not kept:
            continue
        key = tuple(ob.name for ob in kept)
        if key not in shared:
            manager = _manager([(ob.name, ob.mesh()) for ob in kept])
            shared[key] = _Side("obstacles", manager, list(key), -1, min(ob.thickness for ob in kept))
        out.append((shared[key], sides[i]))
    return out
