"""A run as a viser scene recording (``.viser``): the demonstration and its primitive playing in 3D.

viser's scene serializer (``ViserServer.get_scene_serializer()``) records the
scene messages a server sends, with sleeps between frames; viser's own client
build plays such a file back with no Python server
(``index.html?playbackPath=run.viser``), looping. :func:`record_run` builds
the dashboard's picture of a run on a private server bound to 127.0.0.1 (an
OS-chosen port; no client ever connects): lights, the table, the mount plate
and any extra obstacles, a floor grid, the robot playing the demonstration
(solid) and the primitive (the translucent ghost), both racket-centre paths;
then one frame per ``1/fps`` seconds of the movement, for each demonstration
in turn. Links of the ghost that the collision check found in contact turn
red while they are.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from app.core.model.primitive import Primitive

FloatArray = NDArray[np.float64]

__all__ = ["Recording3D", "record_run"]

DEMO_RGB = (235, 120, 30)  # the dashboard's colours (app/ui/common/scene.py)
GHOST_RGB = (40, 120, 255)
GHOST_RGBA = (0.25, 0.5, 1.0, 0.35)
CONTACT_RGBA = (0.9, 0.1, 0.1, 0.85)
PAUSE = 0.6  # s held between demonstrations and before the loop restarts


@dataclass(frozen=True)
class Recording3D:
    """A serialized scene and the camera that frames it.

    Attributes
    ----------
    data : bytes
        The ``.viser`` file.
    duration : float
        Playback length [s].
    camera_position, camera_look_at : tuple of float
        For the client's ``initialCameraPosition`` / ``initialCameraLookAt``.
    n_frames : int
    """

    data: bytes
    duration: float
    camera_position: tuple[float, float, float]
    camera_look_at: tuple[float, float, float]
    n_frames: int


def _segments(path: FloatArray) -> FloatArray:
    return np.stack([path[:-1], path[1:]], axis=1)


def _camera(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    size = float(max(np.linalg.norm(hi - lo), 0.8))
    direction = np.array([1.5, -0.9, 0.45])
    return centre, centre + 1.0 * size * direction / np.linalg.norm(direction)


def _link_meshes(viser_urdf: Any) -> dict[str, list[Any]]:
    """The mesh handles of a ViserUrdf per link name (from the handles' scene names)."""
    out: dict[str, list[Any]] = {}
    for handle in getattr(viser_urdf, "_meshes", []):
        parts = str(getattr(handle, "name", "")).split("/")
        # ViserUrdf names meshes <root>/<joint frames...>/<link>/<visual>
        if len(parts) >= 2:
            out.setdefault(parts[-2], []).append(handle)
    return out


def record_run(
    robot: Any,
    primitive: Primitive,
    demonstrations: Sequence[tuple[FloatArray, FloatArray]] = (),
    *,
    joint_order: Any = None,
    scene: Any = None,
    check: Any = None,
    fps: float = 30.0,
) -> Recording3D:
    """Record the 3D playback of a run.

    Parameters
    ----------
    robot : app.robots.Robot
        Loaded with its visual meshes.
    primitive : Primitive
    demonstrations : sequence of (t, q)
        The run's demonstrations, q (N, n) in the primitive's column order,
        t (N,) from 0 [s]; empty for a bare model file (the robot then plays
        the primitive itself and no ghost is shown).
    joint_order : array of int, optional
        Columns that put the primitive's joints into the robot's order.
    scene : CollisionScene, optional
        Obstacles to draw (default: the robot's default scene).
    check : ExportCheck, optional
        Its contacts colour the ghost's links red while they last.
    fps : float
        Frames per second of movement.

    Returns
    -------
    Recording3D
    """
    import viser
    from viser.extras import ViserUrdf

    from app.export.obstacles import default_scene
    from app.robots.table import add_table

    order = np.arange(primitive.n_joints) if joint_order is None else np.asarray(joint_order)
    scene = default_scene(robot) if scene is None else scene
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints its URL banner
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        recorder = server.get_scene_serializer()
        sc = server.scene
        sc.configure_environment_map(None)
        sc.configure_default_lights(False)
        sc.add_light_ambient("/lights/ambient", intensity=0.55)
        sc.add_light_hemisphere("/lights/sky", intensity=0.6)
        sc.add_light_directional("/lights/key", intensity=1.6, position=(2.0, -2.0, 4.0))
        sc.add_light_directional("/lights/fill", intensity=0.6, position=(-2.0, 2.0, 3.0))
        if scene.table is not None:
            add_table(sc, scene.table, "/table")
        for ob in scene.obstacles:
            sc.add_mesh_simple(f"/obstacles/{ob.name}", ob.mesh().vertices, ob.mesh().faces,
                               color=(120, 124, 130), opacity=0.8)
        floor = scene.table.floor_z if scene.table is not None else (
            scene.workspace.lower[2] if scene.workspace is not None and np.isfinite(scene.workspace.lower[2])
            else 0.0)

        solid = ViserUrdf(server, robot.urdf, root_node_name="/robot")
        ghost = None
        if demonstrations:
            ghost = ViserUrdf(server, robot.fresh_urdf(), root_node_name="/ghost", mesh_color_override=GHOST_RGBA)
            red = ViserUrdf(server, robot.fresh_urdf(), root_node_name="/contact", mesh_color_override=CONTACT_RGBA)
        else:
            red = ViserUrdf(server, robot.fresh_urdf(), root_node_name="/contact", mesh_color_override=CONTACT_RGBA)
        red_links = _link_meshes(red)
        for handles in red_links.values():
            for h in handles:
                h.visible = False

        runs = demonstrations if demonstrations else [None] * primitive.n_demos
        points, frames, total = [], 0, 0.0
        plans = []
        for j, demo in enumerate(runs):
            jj = min(j, primitive.n_demos - 1)
            t = np.arange(primitive.t_start, primitive.t_end + 0.5 / fps, 1.0 / fps)
            t = np.clip(t, primitive.t_start, primitive.t_end)
            q_prim = primitive.evaluate(t, 0, jj)[:, order]
            q_demo = None
            if demo is not None:
                td, qd = np.asarray(demo[0], float), np.asarray(demo[1], float)
                q_demo = np.stack([np.interp(t, td, c) for c in qd.T], axis=1)[:, order]
            path_prim = robot.fk_path(q_prim)
            path_demo = robot.fk_path(q_demo) if q_demo is not None else None
            points += [path_prim] + ([path_demo] if path_demo is not None else [])
            plans.append((jj, t, q_prim, q_demo, path_prim, path_demo))
        points_all = np.vstack(points + [np.zeros((1, 3))])
        look_at, position = _camera(points_all)
        sc.add_grid("/floor", width=4.0, height=4.0, cell_size=0.25, section_size=1.0,
                    position=(float(look_at[0]), float(look_at[1]), float(floor)))

        contacts = check.collisions if check is not None else []
        for jj, t, q_prim, q_demo, path_prim, path_demo in plans:
            traces = [sc.add_line_segments(f"/traces/primitive{jj}", _segments(path_prim), GHOST_RGB,
                                           thickness=0.006)]
            if path_demo is not None:
                traces.append(sc.add_line_segments(f"/traces/demo{jj}", _segments(path_demo), DEMO_RGB,
                                                   thickness=0.006))
            report = contacts[jj] if jj < len(contacts) else None
            shown: set[str] = set()
            for k in range(len(t)):
                solid.update_cfg(robot.urdf_cfg(q_demo[k] if q_demo is not None else q_prim[k]))
                if ghost is not None:
                    ghost.update_cfg(robot.urdf_cfg(q_prim[k]))
                hit = set(report.colliding_bodies(float(t[k]))) if report is not None else set()
                if hit or shown:
                    red.update_cfg(robot.urdf_cfg(q_prim[k]))
                for link in hit ^ shown:
                    for h in red_links.get(link, []):
                        h.visible = link in hit
                shown = hit & set(red_links)
                recorder.insert_sleep(1.0 / fps)
                frames += 1
                total += 1.0 / fps
            for h in (h for link in shown for h in red_links.get(link, [])):
                h.visible = False
            recorder.insert_sleep(PAUSE)
            total += PAUSE
            for handle in traces:
                handle.visible = False
        data = recorder.serialize()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()
    return Recording3D(data, total, tuple(float(v) for v in position), tuple(float(v) for v in look_at), frames)
