"""The whole pre-export check of a primitive: joint limits and collisions, per demonstration.

One call, :func:`check_export`, used by ``lsdp export``, ``lsdp publish``
and the dashboard's Export tab, so all three say the same:

* the joint position / velocity / acceleration limits
  (:func:`app.core.evaluate.joint_limits.check_limits`, with the robot's limits mapped to
  the primitive's joints by name, :meth:`Robot.limits_for`);
* the collision and workspace check (:func:`app.export.collision.check_collisions`)
  against the scene's obstacles, with every self-collision pair it leaves out
  listed with its reason.

A check that was asked for but cannot run (no ``<collision>`` geometry, a
collision mesh that cannot be read) is a failure, not a pass:
:attr:`ExportCheck.collision_error` says why and :attr:`ExportCheck.ok` is
False. Only ``collisions=False`` (``--no-collision``) skips it, and the
check then says "not checked". A limit the robot does not have (no
acceleration limit in a URDF) is named as missing, never reported as passed.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from app.core.evaluate.joint_limits import LimitReport, check_limits
from app.core.model.primitive import Primitive
from app.export.collision import CollisionReport, check_collisions
from app.export.obstacles import CollisionScene

__all__ = ["ExportCheck", "check_export", "limit_keywords"]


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
        Why the collision check was not made ("" when it was): "switched
        off", or the same text as ``collision_error``.
    by_name : bool
        False when the primitive's joint names are not the robot's (the
        robot's order was assumed).
    collision_error : str
        Why the collision check, though asked for, could not run ("" when it
        ran or was switched off). Makes :attr:`ok` False.
    missing_limits : tuple of str
        Limits the robot does not have and that were therefore not checked
        (e.g. ``"acceleration (j1, j2)"``).
    """

    robot: str
    limits: list[LimitReport]
    collisions: list[CollisionReport] = field(default_factory=list)
    collision_skipped: str = ""
    by_name: bool = True
    collision_error: str = ""
    missing_limits: tuple[str, ...] = ()

    @property
    def limits_ok(self) -> bool:
        return all(r.ok for r in self.limits)

    @property
    def collisions_ok(self) -> bool:
        return all(r.ok for r in self.collisions)

    @property
    def ok(self) -> bool:
        """Within every limit and collision-free; False when a collision check asked for could not run."""
        return self.limits_ok and self.collisions_ok and not self.collision_error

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
        if self.missing_limits:
            out.append(f"  {', '.join(self.missing_limits)} limit(s) NOT CHECKED: the robot has none "
                       "(robot.json marks them missing; lsdp robot add --acc-limits)")
        if self.collisions:
            out.extend(f"  {line}" for line in self.collisions[0].skipped_lines())
        if self.collision_error:
            out.append(f"  collisions CANNOT BE CHECKED: {self.collision_error}")
        elif self.collision_skipped:
            out.append(f"  collisions NOT CHECKED: {self.collision_skipped}")
        return out

    def summary(self) -> str:
        """One line: pass, or the first problem."""
        if self.collision_error and self.limits_ok and self.collisions_ok:
            return f"collision check cannot run: {self.collision_error}"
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


def limit_keywords(limits: dict[str, Any], names: Any) -> tuple[dict[str, Any], list[str]]:
    """:func:`check_limits` keywords from :meth:`Robot.limits_for`, without the limits the robot lacks.

    Parameters
    ----------
    limits : dict
        ``lower``, ``upper``, ``vel_limits``, ``acc_limits`` (n,) each.
    names : sequence of str
        The joints' names.

    Returns
    -------
    kwargs : dict
        The same, with ``vel_limits`` / ``acc_limits`` None when no joint has one (so they are not
        reported as checked).
    missing : list of str
        ``"acceleration"`` (no joint has one), ``"velocity (j5)"``, ``"position (wrist)"`` (some joints
        lack one: a continuous joint has no position limits).
    """
    kwargs: dict[str, Any] = dict(limits)
    missing = []
    free = np.isinf(np.asarray(limits["lower"], dtype=np.float64)) & np.isinf(np.asarray(limits["upper"],
                                                                                       dtype=np.float64))
    if np.all(free):
        kwargs["lower"] = kwargs["upper"] = None
        missing.append("position")
    elif np.any(free):  # continuous joints
        missing.append(f"position ({', '.join(n for n, f in zip(names, free, strict=True) if f)})")
    for key, what in (("vel_limits", "velocity"), ("acc_limits", "acceleration")):
        values = np.asarray(limits[key], dtype=np.float64)
        if np.all(np.isinf(values)):
            kwargs[key] = None  # not "checked": the robot has no such limit
            missing.append(what)
        elif np.any(np.isinf(values)):
            missing.append(f"{what} ({', '.join(n for n, v in zip(names, values, strict=True) if np.isinf(v))})")
    return kwargs, missing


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
    kwargs, missing = limit_keywords(limits, names)
    lim = [check_limits(primitive, None, **kwargs, joint_names=names, demo=j, n_samples=samples) for j in demos]
    if not collisions:
        return ExportCheck(robot.name, lim, [], "switched off", by_name, missing_limits=tuple(missing))
    if any(v.side == "non-finite" for r in lim for v in r.violations):
        # the limit check fails it already, and the collision check's grid follows the arm's speed:
        # a NaN or infinite q or q̇ makes it its largest, 400 000 poses for nothing
        return ExportCheck(robot.name, lim, [], "the movement has non-finite values (see the limit check)",
                           by_name, missing_limits=tuple(missing))
    try:
        col = [check_collisions(primitive, robot, scene, demo=j, joint_order=order) for j in demos]
    except ValueError as err:  # no collision geometry, unreadable collision mesh
        return ExportCheck(robot.name, lim, [], str(err), by_name, collision_error=str(err),
                           missing_limits=tuple(missing))
    return ExportCheck(robot.name, lim, col, "", by_name, missing_limits=tuple(missing))
