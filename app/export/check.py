"""The whole pre-export check of a primitive: joint limits and collisions, per demonstration.

One call, :func:`check_export`, used by ``lsdp export``, ``lsdp publish``
and the dashboard's Export tab, so all three say the same:

* the joint position / velocity / acceleration limits
  (:func:`app.core.evaluate.joint_limits.check_limits`, with the robot's limits mapped to
  the primitive's joints by name, :meth:`Robot.limits_for`);
* the collision and workspace check (:func:`app.export.collision.check_collisions`)
  against the scene's obstacles, when the robot has collision geometry.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from app.core.evaluate.joint_limits import LimitReport, check_limits
from app.core.model.primitive import Primitive
from app.export.collision import CollisionReport, check_collisions
from app.export.obstacles import CollisionScene

__all__ = ["ExportCheck", "check_export"]


@dataclass(frozen=True)
class ExportCheck:
    """Limits and collisions of one primitive against one robot.

    Attributes
    ----------
    robot : str
        The robot's name.
    limits : list of LimitReport
        One per demonstration (one unless cLSDP).
    collisions : list of CollisionReport
        One per demonstration; empty when not checked (see ``collision_skipped``).
    collision_skipped : str
        Why the collision check was not made ("" when it was).
    by_name : bool
        False when the primitive's joint names are not the robot's (the
        robot's order was assumed).
    """

    robot: str
    limits: list[LimitReport]
    collisions: list[CollisionReport] = field(default_factory=list)
    collision_skipped: str = ""
    by_name: bool = True

    @property
    def limits_ok(self) -> bool:
        return all(r.ok for r in self.limits)

    @property
    def collisions_ok(self) -> bool:
        return all(r.ok for r in self.collisions)

    @property
    def ok(self) -> bool:
        """Within every limit and collision-free (an unchecked collision does not fail)."""
        return self.limits_ok and self.collisions_ok

    def __bool__(self) -> bool:
        return self.ok

    @property
    def n_problems(self) -> int:
        """Limit violations plus contact intervals, over all demonstrations."""
        return sum(len(r.violations) for r in self.limits) + sum(len(r.contacts) for r in self.collisions)

    def lines(self) -> list[str]:
        """The report as text lines (``lsdp export`` prints them)."""
        out = []
        many = len(self.limits) > 1
        for j, lim in enumerate(self.limits):
            tag = f"demo {j}: " if many else ""
            if lim.ok:
                out.append(f"  {tag}limits PASS ({', '.join(lim.checked) or 'none given'})")
            else:
                out.extend(f"  {tag}VIOLATION {v}" for v in lim.violations)
            if j < len(self.collisions):
                col = self.collisions[j]
                if col.ok:
                    out.append(f"  {tag}collisions PASS, {col.clearance_text()}")
                else:
                    out.extend(f"  {tag}COLLISION {c}" for c in col.contacts)
                    out.append(f"  {tag}{col.clearance_text()}")
        if self.collision_skipped:
            out.append(f"  collisions NOT CHECKED: {self.collision_skipped}")
        return out

    def summary(self) -> str:
        """One line: pass, or the first problem."""
        if self.ok:
            extra = ("; collisions not checked" if self.collision_skipped else
                     f"; {self.collisions[0].summary()}" if self.collisions else "")
            return f"within limits{extra}"
        for lim in self.limits:
            if not lim.ok:
                return f"{len(lim.violations)} limit violation(s), first: {lim.violations[0]}"
        for col in self.collisions:
            if not col.ok:
                return col.summary()
        return "fails"  # pragma: no cover - unreachable


def check_export(
    primitive: Primitive,
    robot: Any,
    scene: CollisionScene | None = None,
    *,
    samples: int | None = None,
    collisions: bool = True,
) -> ExportCheck:
    """Check a primitive's limits and collisions for every demonstration it encodes.

    Parameters
    ----------
    primitive : Primitive
    robot : app.robots.Robot
    scene : CollisionScene, optional
        Obstacles (default: :func:`app.export.obstacles.default_scene`).
    samples : int, optional
        Time samples of the limit check over ``[t_start, t_end]`` (default: the
        1 kHz grid of :func:`app.core.evaluate.joint_limits.check_times`, as the
        dashboard's Safety tab; the collision check sets its own grid from the arm's speed).
    collisions : bool
        Make the collision check (False: limits only).

    Returns
    -------
    ExportCheck

    Raises
    ------
    ValueError
        When the joint count differs from the robot's.
    """
    robot.check_joint_count(primitive.n_joints, "primitive")
    names, limits, by_name = robot.limits_for(primitive.joint_names, "primitive")
    order = robot.column_order(names, "primitive")
    demos = range(max(1, primitive.n_demos))
    lim = [check_limits(primitive, None, **limits, joint_names=names, demo=j, n_samples=samples) for j in demos]
    if not collisions:
        return ExportCheck(robot.name, lim, [], "switched off", by_name)
    try:
        col = [check_collisions(primitive, robot, scene, demo=j, joint_order=order) for j in demos]
    except ValueError as err:  # no collision geometry, unreadable collision mesh
        return ExportCheck(robot.name, lim, [], str(err), by_name)
    return ExportCheck(robot.name, lim, col, "", by_name)
