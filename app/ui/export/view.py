"""What the Export tab adds to a view: the obstacle editor, the red contact overlay, the shaded stretches.

- :func:`shared_scene` / :func:`set_shared_scene`: the collision scene
  (:class:`app.export.obstacles.CollisionScene`) all tabs of one dashboard
  check against, the robot's default until someone edits it;
- :class:`ContactOverlay`: a red copy of the robot in this tab's 3D scene
  whose colliding links (and the obstacle pieces they hit) are shown, posed
  at the first contact, while a failing report is displayed;
- :class:`ObstacleEditor`: the "Obstacles" folder (table and mount on/off,
  floor height, margin, boxes with a size and a centre, or a scene JSON
  file), drawing the extra boxes in this tab's 3D view;
- :func:`violation_spans`: the time stretches where a joint limit is exceeded
  (the joint plots shade them).
"""

from __future__ import annotations

import dataclasses
import json
import math
import threading
import weakref
from collections.abc import Callable
from typing import Any

import numpy as np

from app.export.obstacles import CollisionScene, Obstacle, SceneError, Workspace, default_scene
from app.export.recording import _link_meshes

__all__ = ["ContactOverlay", "ObstacleEditor", "shared_scene", "set_shared_scene", "violation_spans"]

CONTACT_RGBA = (0.95, 0.1, 0.1, 0.9)
_SCENES: weakref.WeakKeyDictionary[Any, CollisionScene] = weakref.WeakKeyDictionary()
_SCENES_LOCK = threading.Lock()


def shared_scene(ctx: Any, robot: Any) -> CollisionScene:
    """The collision scene of a dashboard (``ctx``), the robot's default until edited."""
    with _SCENES_LOCK:
        scene = _SCENES.get(ctx)
        if scene is None:
            scene = default_scene(robot)
            _SCENES[ctx] = scene
        return scene


def set_shared_scene(ctx: Any, scene: CollisionScene) -> None:
    with _SCENES_LOCK:
        _SCENES[ctx] = scene


def violation_spans(primitive: Any, t: np.ndarray, limits: dict[str, np.ndarray], demo: int = 0) -> list[tuple[float, float]]:
    """Time stretches [s] where any joint exceeds a position, velocity or acceleration limit.

    Parameters
    ----------
    primitive : Primitive
    t : ndarray, shape (N,)
        The check's grid [s].
    limits : dict
        ``lower``, ``upper``, ``vel_limits``, ``acc_limits`` (n,), the
        :meth:`Robot.limits_for` mapping.
    demo : int
    """
    q = primitive.evaluate(t, 0, demo)
    qd = np.abs(primitive.evaluate(t, 1, demo))
    qdd = np.abs(primitive.evaluate(t, 2, demo))
    bad = ((q < limits["lower"]) | (q > limits["upper"]) | (qd > limits["vel_limits"])
           | (qdd > limits["acc_limits"]) | ~np.isfinite(q)).any(axis=1)
    spans = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        spans.append((float(t[a]), float(t[max(b - 1, a)])))
    return spans


class ContactOverlay:
    """Red copies of the links in contact (posed at the contact) and of the obstacles they hit."""

    def __init__(self, target: Any, robot: Any) -> None:
        self.target = target
        self.robot = robot
        self.frame = target.scene.add_frame("/contact", show_axes=False, visible=False)
        self.urdf: Any = None  # the red robot, built on the first contact shown (half a second)
        self.links: dict[str, list[Any]] = {}
        self._obstacles: list[Any] = []
        self.shown: set[str] = set()

    def show(self, q: np.ndarray, bodies: set[str], obstacles: list[Obstacle]) -> None:
        """Pose the red robot at ``q`` (robot order, rad), show ``bodies``' links and the hit ``obstacles``."""
        if self.urdf is None:
            from viser.extras import ViserUrdf

            self.urdf = ViserUrdf(self.target, self.robot.fresh_urdf(), root_node_name="/contact/robot",
                                  mesh_color_override=CONTACT_RGBA)
            self.links = _link_meshes(self.urdf)
        self.urdf.update_cfg(self.robot.urdf_cfg(np.asarray(q, dtype=float)))
        for link, handles in self.links.items():
            for h in handles:
                h.visible = link in bodies
        for h in self._obstacles:
            h.remove()
        self._obstacles = [
            self.target.scene.add_mesh_simple(f"/contact/obstacles/{i}", ob.mesh().vertices, ob.mesh().faces,
                                              color=(240, 30, 30), opacity=0.55)
            for i, ob in enumerate(obstacles)
        ]
        self.shown = set(bodies) & set(self.links)
        self.frame.visible = True

    def hide(self) -> None:
        for handles in self.links.values():
            for h in handles:
                h.visible = False
        for h in self._obstacles:
            h.remove()
        self._obstacles = []
        self.shown = set()
        self.frame.visible = False


class ObstacleEditor:
    """The "Obstacles" folder of the Export tab.

    Parameters
    ----------
    view : ClientView
    on_change : callable
        ``on_change(scene)`` after the shared scene changed (re-check).
    """

    def __init__(self, view: Any, on_change: Callable[[CollisionScene], None]) -> None:
        self.view = view
        self.on_change = on_change
        self.default = default_scene(view.robot)
        scene = shared_scene(view.ctx, view.robot)
        gui = view.gui
        self._drawn: dict[str, Any] = {}
        with gui.add_folder("Obstacles", expand_by_default=False):
            gui.add_markdown("What the collision check tests against (shared by every tab); "
                             "a scene JSON as for `lsdp export --scene` sets everything at once.")
            self.table = gui.add_checkbox("Table", scene.table is not None, disabled=self.default.table is None)
            self.mount = gui.add_checkbox("Mount plate", any(o.name == "mount" for o in scene.obstacles))
            floor = scene.workspace.lower[2] if scene.workspace is not None else -1.67
            self.floor = gui.add_number("Floor z (m)", float(floor), step=0.01)
            self.margin = gui.add_number("Margin (mm)", round(scene.margin * 1000.0, 3), min=0.0, step=1.0)
            self.box_name = gui.add_text("Box name", "box 1")
            self.box_size = gui.add_vector3("Box size (m)", (0.3, 0.3, 0.3), min=(0.001,) * 3, step=0.01)
            self.box_centre = gui.add_vector3("Box centre (m)", (0.0, -0.8, -0.6), step=0.01)
            self.add_box = gui.add_button("Add / replace box")
            self.boxes = gui.add_dropdown("Boxes", ("—",), initial_value="—")
            self.remove_box = gui.add_button("Remove box")
            self.upload = gui.add_upload_button("Load scene JSON", mime_type="application/json")
            self.listing = gui.add_markdown("")
        guard = view.guard
        for handle in (self.table, self.mount, self.floor, self.margin):
            handle.on_update(guard(lambda _e: self.apply(self.from_controls()), title="Obstacles not changed"))
        self.add_box.on_click(guard(lambda _e: self.apply(self.with_box()), title="Box not added"))
        self.remove_box.on_click(guard(lambda _e: self.apply(self.without_box()), title="Box not removed"))
        self.upload.on_upload(guard(lambda e: self.apply(self.from_json(e.target.value.content)),
                                    title="Scene not loaded"))
        self._count = 0
        self._show(scene)

    # -- building scenes from the controls (ValueError -> a notification) ----
    def from_controls(self) -> CollisionScene:
        scene = shared_scene(self.view.ctx, self.view.robot)
        obstacles = tuple(o for o in scene.obstacles if o.name != "mount")
        default_mount = [o for o in self.default.obstacles if o.name == "mount"]
        if self.mount.value:
            obstacles = tuple(default_mount) + obstacles
        floor = float(self.floor.value)
        if not math.isfinite(floor):
            raise ValueError(f"floor z: expected a number of metres, got {floor!r}")
        ws = scene.workspace or Workspace()
        ws = Workspace(lower=(ws.lower[0], ws.lower[1], floor), upper=ws.upper)
        return dataclasses.replace(scene, table=self.default.table if self.table.value else None,
                                   obstacles=obstacles, workspace=ws, margin=float(self.margin.value) / 1000.0)

    def with_box(self) -> CollisionScene:
        name = str(self.box_name.value).strip()
        if name in ("mount",):
            raise ValueError("the name 'mount' is the mount plate's; choose another")
        box = Obstacle(name, "box", tuple(self.box_size.value), tuple(self.box_centre.value))
        return shared_scene(self.view.ctx, self.view.robot).with_obstacle(box)

    def without_box(self) -> CollisionScene:
        scene = shared_scene(self.view.ctx, self.view.robot)
        name = str(self.boxes.value)
        return dataclasses.replace(scene, obstacles=tuple(o for o in scene.obstacles if o.name != name))

    def from_json(self, content: bytes) -> CollisionScene:
        try:
            data = json.loads(content.decode("utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise ValueError(f"scene file: not JSON ({err})") from None
        try:
            return CollisionScene.from_dict(data, base=self.default)
        except SceneError as err:
            raise ValueError(f"scene file: {err}") from None

    # -- applying ------------------------------------------------------------
    def apply(self, scene: CollisionScene) -> None:
        set_shared_scene(self.view.ctx, scene)
        self._show(scene)
        self.on_change(scene)

    def _show(self, scene: CollisionScene) -> None:
        """Draw the extra boxes (not the mount: the dashboard draws none) and list everything."""
        names = {o.name for o in scene.obstacles if o.name != "mount"}
        for name in list(self._drawn):
            if name not in names:
                self._drawn.pop(name).remove()
        for ob in scene.obstacles:
            if ob.name == "mount":
                continue
            if ob.name in self._drawn:
                self._drawn.pop(ob.name).remove()
            mesh = ob.mesh()
            self._count += 1
            self._drawn[ob.name] = self.view.target.scene.add_mesh_simple(
                f"/obstacles/box{self._count}", mesh.vertices, mesh.faces, color=(130, 135, 145), opacity=0.7)
        boxes = tuple(sorted(names)) or ("—",)
        self.boxes.options = boxes
        self.boxes.value = boxes[0]
        lines = []
        if scene.table is not None:
            lines.append("table (top, net, posts, legs)")
        lines += [f"{o.name}: {o.shape} {' × '.join(f'{s:g}' for s in o.size)} m at "
                  f"({', '.join(f'{v:.2f}' for v in o.xyz)})" for o in scene.obstacles]
        if scene.workspace is not None:
            lines.append(f"floor at z = {scene.workspace.lower[2]:.2f} m")
        if scene.margin:
            lines.append(f"margin {scene.margin * 1000:.0f} mm")
        self.listing.content = "Checked against: " + ("; ".join(lines) if lines else "nothing but itself")
