"""The 3D scene: :class:`World` (lights, table, floor, starting camera; shared
by every tab) and :class:`RobotScene` (one per view: robot, ghost,
racket-centre traces, balls).

:class:`RobotScene` holds handles only. Per-frame updates
(:meth:`RobotScene.set_pose`) are made by the player thread alone; static
content (traces, balls) is replaced when the selection changes.
"""

from __future__ import annotations

import math

import threading
from typing import Any

import numpy as np
import viser
from numpy.typing import NDArray
from viser.extras import ViserUrdf

FloatArray = NDArray[np.float64]

DEMO_COLOR = (235, 120, 30)  # orange: the demonstration and its trace
GHOST_COLOR = (40, 120, 255)  # blue: the learned primitive
GHOST_RGBA = (0.25, 0.5, 1.0, 0.35)
#: Colours of ghosts 1..4 (RGB 0..255): blue, green, purple, crimson; the plots use the same.
GHOST_COLORS = ((40, 120, 255), (30, 160, 70), (150, 70, 200), (210, 40, 90))
MAX_GHOSTS = len(GHOST_COLORS)
ALL_COLOR = (150, 150, 160)  # faint grey: every other demonstration
BALL_COLOR = (250, 210, 40)
MAX_TRACE_POINTS = 400


def _segments(path: FloatArray, max_points: int = MAX_TRACE_POINTS) -> FloatArray:
    """Polyline (M, 3) -> line segments (S, 2, 3), decimated to ``max_points``."""
    path = np.asarray(path, dtype=np.float64)
    if path.shape[0] > max_points:
        idx = np.unique(np.linspace(0, path.shape[0] - 1, max_points).round().astype(int))
        path = path[idx]
    return np.stack([path[:-1], path[1:]], axis=1)


def _quat_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Hamilton product of quaternions (wxyz), broadcasting over leading axes."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


class PoseTrack:
    """Precomputed joint-frame poses of one ViserUrdf over a whole clip.

    ViserUrdf.update_cfg walks the URDF's scene graph and converts rotation
    matrices for every joint on every frame (about 5 ms for the WAM). The
    clip is known in advance, so its joint-frame rotations (revolute) and
    positions (prismatic) are computed once, vectorised; a frame then only
    assigns the moving joints' ``wxyz``/``position``.

    Attributes
    ----------
    rotations : list of (handle, ndarray (N, 4))
    translations : list of (handle, ndarray (N, 3))
    """

    def __init__(self, rotations: list[tuple[Any, FloatArray]], translations: list[tuple[Any, FloatArray]]) -> None:
        self.rotations = rotations
        self.translations = translations
        self._last = -1

    def apply(self, i: int) -> None:
        """Put the robot into the clip's sample ``i``.

        viser's pose setters compare every value with ``np.allclose`` (about
        30 µs each, most of a frame with four ghosts); the track writes the
        node state and queues viser's own Set*Message directly, and skips a
        frame equal to the last one sent.
        """
        if i == self._last:
            return
        self._last = i
        from viser import _messages

        for handle, wxyz in self.rotations:
            impl = getattr(handle, "_impl", None)
            if impl is None or not hasattr(impl.api, "_queue_scene_message"):  # pragma: no cover
                handle.wxyz = wxyz[i]
                continue
            row = wxyz[i]
            impl.wxyz[:] = row
            impl.api._queue_scene_message(_messages.SetOrientationMessage(impl.name, tuple(row.tolist())))
        for handle, pos in self.translations:
            impl = getattr(handle, "_impl", None)
            if impl is None or not hasattr(impl.api, "_queue_scene_message"):  # pragma: no cover
                handle.position = pos[i]
                continue
            row = pos[i]
            impl.position[:] = row
            impl.api._queue_scene_message(_messages.SetPositionMessage(impl.name, tuple(row.tolist())))


_SHARED_MODELS: dict[str, Any] = {}
_SHARED_LOCK = threading.Lock()


def _shared_model(robot: Any) -> Any:
    """One extra yourdfpy model of ``robot``'s URDF file per process (ghosts 2..4 of every view)."""
    key = str(getattr(robot, "urdf_path", id(robot)))
    with _SHARED_LOCK:
        model = _SHARED_MODELS.get(key)
        if model is None:
            model = _SHARED_MODELS[key] = robot.fresh_urdf()
        return model


class _Body:
    """One ViserUrdf under its own frame, fed in robot (recording) joint order."""

    def __init__(
        self,
        target: Any,
        robot: Any,
        root: str,
        color: tuple[float, float, float, float] | None,
        *,
        own_model: bool | str,
    ) -> None:
        self.robot = robot
        self.frame = target.scene.add_frame(root, show_axes=False)
        # ViserUrdf.update_cfg mutates its model: ghost 1 (posed by set_pose) gets its own
        # copy; ghosts 2..4 are posed by tracks (read-only) and, once each, at the home pose
        # (ensure_ghosts: the same pose from any thread, so sharing is harmless); they share
        # one model of the robot's file (loaded once per process: tens of ms each).
        model = (robot.fresh_urdf() if own_model is True else _shared_model(robot)) if own_model else robot.urdf
        self.model = model
        self.urdf = ViserUrdf(target, model, root_node_name=root, mesh_color_override=color)

    def update(self, q: FloatArray) -> None:
        """Set the joint angles ``q`` (n,) in robot/recording order (rad)."""
        self.urdf.update_cfg(self.robot.urdf_cfg(q))

    def track(self, q: FloatArray) -> PoseTrack:
        """Joint-frame poses for a trajectory ``q`` (N, n) in robot order (rad)."""
        from viser import transforms as vtf

        model = self.model
        cfg = np.atleast_2d(self.robot.urdf_cfg(np.atleast_2d(q)))  # (N, n_cfg)
        names = list(model.actuated_joint_names)
        dof = [int(ix[0]) for ix in model.actuated_dof_indices]
        col = {n: dof[k] for k, n in enumerate(names)}
        rotations: list[tuple[Any, FloatArray]] = []
        translations: list[tuple[Any, FloatArray]] = []
        scale = float(getattr(self.urdf, "_scale", 1.0))
        # ViserUrdf keeps the visual joint frames first, in joint_map order.
        joints = list(model.joint_map.values())
        for joint, handle in zip(joints, self.urdf._joint_frames[: len(joints)], strict=True):
            if joint.type not in ("revolute", "continuous", "prismatic"):
                continue
            if joint.mimic is not None:
                src = col.get(joint.mimic.joint)
                value = (cfg[:, src] if src is not None else 0.0) * joint.mimic.multiplier + joint.mimic.offset
                value = np.broadcast_to(value, cfg.shape[:1])
            else:
                value = cfg[:, col[joint.name]]
            origin = np.eye(4) if joint.origin is None else np.asarray(joint.origin, float)
            axis = np.asarray(joint.axis if joint.axis is not None else (1.0, 0.0, 0.0), float)
            axis = axis / np.linalg.norm(axis)
            q0 = vtf.SO3.from_matrix(origin[:3, :3]).wxyz
            if joint.type == "prismatic":
                pos = origin[:3, 3][None, :] + (value[:, None] * axis[None, :]) @ origin[:3, :3].T
                translations.append((handle, scale * pos))
            else:
                half = 0.5 * value
                qa = np.column_stack([np.cos(half), np.sin(half)[:, None] * axis[None, :]])
                rotations.append((handle, _quat_mul(q0[None, :], qa)))
        return PoseTrack(rotations, translations)


class World:
    """What every browser tab shows alike: lights and the starting camera (added once to
    the server-wide scene), the lab table and the floor grid (:meth:`add_props`: each view
    adds them to its own scene once its playback controls are on the page, so that a new
    tab's first paint waits for no mesh; software WebGL takes seconds per lit frame).

    Parameters
    ----------
    server : viser.ViserServer
    robot : app.robots.Robot
    table : bool
        Add the lab table (from :mod:`app.robots.table`) when available.
    """

    def __init__(self, server: viser.ViserServer, robot: Any, *, table: bool = True) -> None:
        self.server = server
        self.robot = robot
        self._table = None
        scene = server.scene
        # Software WebGL freezes for seconds with the default HDRI: use lights.
        scene.configure_environment_map(None)
        scene.configure_default_lights(False)
        scene.add_light_ambient("/lights/ambient", intensity=0.55)
        scene.add_light_hemisphere("/lights/sky", intensity=0.6)
        # viser's directional lights shine from their position to the origin.
        scene.add_light_directional("/lights/key", intensity=1.6, position=(2.0, -2.0, 4.0))
        scene.add_light_directional("/lights/fill", intensity=0.6, position=(-2.0, 2.0, 3.0))
        self.table_handles: list[Any] = []
        self.floor_z: float | None = None
        if table:
            self._add_table()
        home = np.asarray(getattr(robot, "home", np.zeros(len(robot.joint_names))), float)
        self.frame_camera(home)

    def _add_table(self) -> None:
        """The robot's scene (:func:`app.export.obstacles.default_scene`): the
        table-tennis table for the WAM's lab mount, a robot's scene file's
        table, else none (the floor at the robot's base). The table is added to
        each view's scene by :meth:`add_props`."""
        from app.export.obstacles import SceneError, default_scene

        try:
            scene = default_scene(self.robot)
        except SceneError:
            return  # the Export tab reports a broken scene file; the view still shows the arm
        if scene.workspace is not None and math.isfinite(scene.workspace.lower[2]):
            self.floor_z = float(scene.workspace.lower[2])
        if scene.table is not None:
            self.floor_z = float(scene.table.floor_z)
            self._table = scene.table

    def add_props(self, target: Any) -> list[Any]:
        """Add the table and the floor grid to ``target``'s scene (a tab's client, or the
        server for a headless view); returns their handles."""
        from app.robots.table import add_table

        handles = list(add_table(target.scene, self._table, "/table")) if self._table is not None else []
        handles.append(target.scene.add_grid("/floor", **self._floor))
        if target is self.server:
            self.table_handles = handles
        return handles

    def frame_camera(self, q_home: FloatArray) -> None:
        """Point the initial camera (and "reset view") at the robot."""
        pts: list[FloatArray] = []
        try:
            scene = self.robot.urdf.scene
            if scene is not None:
                b = np.asarray(scene.bounds, dtype=np.float64)
                pts.extend([b[0], b[1]])
        except Exception:
            pass
        try:
            pts.append(np.asarray(self.robot.fk_path(np.asarray(q_home)[None, :]))[0])
        except Exception:
            pass
        if not pts:
            pts = [np.zeros(3), np.array([0.0, 0.0, 1.0])]
        p = np.vstack(pts)
        lo, hi = p.min(axis=0), p.max(axis=0)
        centre = 0.5 * (lo + hi)
        size = float(max(np.linalg.norm(hi - lo), 0.8))
        # From the table side (-y), a little from the right and above.
        direction = np.array([1.5, -0.9, 0.45])
        direction /= np.linalg.norm(direction)
        self.camera_look_at = centre
        self.camera_position = centre + 1.15 * size * direction
        self.server.initial_camera.look_at = tuple(centre)
        self.server.initial_camera.position = tuple(self.camera_position)
        self._floor = dict(width=4.0, height=4.0, cell_size=0.25, section_size=1.0,
                           position=(float(centre[0]), float(centre[1]),
                                     float(self.floor_z if self.floor_z is not None else min(lo[2], 0.0))))


class RobotScene:
    """What one view shows in 3D: the robot, its ghost, traces, markers, balls.

    Parameters
    ----------
    target : viser.ClientHandle or viser.ViserServer
        Whose scene: a browser tab's (``client.scene``) or, for a headless
        view, the server-wide one.
    robot : app.robots.Robot
        The robot model (joint names in recording order, URDF, ``fk_path``).
    """

    def __init__(self, target: Any, robot: Any) -> None:
        self.target = target
        self.robot = robot
        scene = target.scene
        self.body = _Body(target, robot, "/robot", None, own_model=False)
        self.ghost = _Body(target, robot, "/ghost", GHOST_RGBA, own_model=True)
        self.ghost.frame.visible = False
        self.demo_trace = scene.add_line_segments(
            "/traces/demo", np.zeros((1, 2, 3)), DEMO_COLOR, thickness=0.006, visible=False
        )
        self.ghost_trace = scene.add_line_segments(
            "/traces/ghost", np.zeros((1, 2, 3)), GHOST_COLOR, thickness=0.006, visible=False
        )
        self.all_traces = scene.add_line_segments(
            "/traces/all", np.zeros((1, 2, 3)), ALL_COLOR, thickness=0.002, visible=False
        )
        self.demo_marker = scene.add_icosphere(
            "/markers/demo", radius=0.02, color=DEMO_COLOR, visible=False
        )
        self.ghost_marker = scene.add_icosphere(
            "/markers/ghost", radius=0.02, color=GHOST_COLOR, visible=False
        )
        self.balls = scene.add_point_cloud(
            "/balls/all", np.zeros((1, 3)), BALL_COLOR, point_size=0.015,
            point_shape="circle", precision="float32", visible=False,  # float16: mm steps at 2 m
        )
        self.ball = scene.add_icosphere(
            "/balls/current", radius=0.02, color=BALL_COLOR, visible=False
        )
        home = np.asarray(getattr(robot, "home", np.zeros(len(robot.joint_names))), float)
        self.home = home
        self.body.update(home)
        self.ghost.update(home)
        #: ghost bodies 1..4 (made when first needed) and their traces
        self.ghosts: list[_Body] = [self.ghost]
        self.ghost_traces: list[Any] = [self.ghost_trace]
        self.n_ghosts_shown = 0
        self._ghosts_lock = threading.Lock()
        self._prewarm: threading.Thread | None = None

    def ensure_ghosts(self, k: int) -> None:
        """Make sure ghost bodies 1..k exist (k <= 4); extra ones start hidden."""
        k = min(int(k), MAX_GHOSTS)
        if len(self.ghosts) >= k:
            return
        with self._ghosts_lock:  # (the prewarm thread may be making one right now)
            while len(self.ghosts) < k:
                j = len(self.ghosts)
                r, g, b = GHOST_COLORS[j]
                body = _Body(self.target, self.robot, f"/ghost{j + 1}", (r / 255, g / 255, b / 255, 0.35),
                             own_model="shared")
                body.frame.visible = False
                body.update(self.home)
                trace = self.target.scene.add_line_segments(
                    f"/traces/ghost{j + 1}", np.zeros((1, 2, 3)), GHOST_COLORS[j], thickness=0.005, visible=False
                )
                self.ghost_traces.append(trace)
                self.ghosts.append(body)

    def prewarm_ghosts(self) -> None:
        """Make ghost bodies 2..4 on a background thread (once): a first "four
        ghosts" then only shows them (making one is ~0.2 s of meshes)."""
        if self._prewarm is not None or len(self.ghosts) >= MAX_GHOSTS:
            return

        def run() -> None:
            for k in range(2, MAX_GHOSTS + 1):  # one at a time: a callback waits for one body at most
                try:
                    self.ensure_ghosts(k)
                except Exception:  # the tab closed meanwhile: nothing to make
                    return

        self._prewarm = threading.Thread(target=run, name="lsdp-ghost-prewarm", daemon=True)
        self._prewarm.start()

    # --- static content ----------------------------------------------------
    def set_traces(self, path: FloatArray | None, ghost_path: FloatArray | list[FloatArray | None] | None) -> None:
        """Racket-centre paths (M, 3) of the demonstration and of the ghost(s)
        (one path, or a list with one per ghost)."""
        ghost_paths = list(ghost_path) if isinstance(ghost_path, list) else [ghost_path]
        self.ensure_ghosts(len(ghost_paths))
        pairs = [(self.demo_trace, path)] + [
            (h, ghost_paths[k] if k < len(ghost_paths) else None) for k, h in enumerate(self.ghost_traces)
        ]
        for handle, p in pairs:
            if p is None or len(p) < 2:
                if handle.visible:
                    handle.visible = False
            else:
                handle.points = _segments(p)
                handle.visible = True

    def set_all_traces(self, paths: list[FloatArray] | None) -> None:
        """Faint traces of all demonstrations (None or [] hides them)."""
        segs = [_segments(p, 150) for p in (paths or []) if p is not None and len(p) >= 2]
        if not segs:
            self.all_traces.visible = False
            return
        self.all_traces.points = np.concatenate(segs, axis=0)
        self.all_traces.visible = True

    def set_balls(self, balls: FloatArray | None) -> None:
        """Ball observations (K, 4) ``(t, x, y, z)``; None hides them."""
        if balls is None or len(balls) == 0:
            self.balls.visible = False
            self.ball.visible = False
            return
        self.balls.points = np.asarray(balls[:, 1:4], dtype=np.float32)
        self.balls.visible = True

    def show_ghost(self, visible: bool) -> None:
        """Show ghost 1 alone (or no ghost)."""
        self.show_ghosts(1 if visible else 0)

    def show_ghosts(self, k: int) -> None:
        """Show ghosts 1..k, hide the others."""
        self.ensure_ghosts(k)
        for j, body in enumerate(self.ghosts):
            if body.frame.visible != (j < k):
                body.frame.visible = j < k
        self.ghost_marker.visible = k > 0
        self.n_ghosts_shown = k

    # --- per frame (player thread only) -------------------------------------
    def set_frame(
        self,
        tracks: tuple[PoseTrack, Any],
        i: int,
        *,
        marker: FloatArray | None = None,
        ghost_marker: FloatArray | None = None,
        ball: FloatArray | None = None,
    ) -> None:
        """Show sample ``i`` of precomputed tracks (robot and ghosts in one frame)."""
        ghosts = tracks[1]
        if ghosts is None:
            ghosts = []
        elif isinstance(ghosts, PoseTrack):
            ghosts = [ghosts]
        with self.target.atomic():
            tracks[0].apply(i)
            for g in ghosts:
                g.apply(i)
            self._markers(marker, ghost_marker if ghosts else None, ball)

    def _markers(self, marker: FloatArray | None, ghost_marker: FloatArray | None,
                 ball: FloatArray | None) -> None:
        for handle, p in ((self.demo_marker, marker), (self.ghost_marker, ghost_marker), (self.ball, ball)):
            if p is None:
                if handle.visible:
                    handle.visible = False
            else:
                handle.position = p
                if not handle.visible:
                    handle.visible = True

    def set_pose(
        self,
        q: FloatArray,
        q_ghost: FloatArray | None,
        *,
        marker: FloatArray | None = None,
        ghost_marker: FloatArray | None = None,
        ball: FloatArray | None = None,
    ) -> None:
        """Move robot and ghost (and markers) in one frame (``server.atomic``)."""
        with self.target.atomic():
            self.body.update(q)
            if q_ghost is not None:
                self.ghost.update(q_ghost)
            self._markers(marker, ghost_marker if q_ghost is not None else None, ball)
