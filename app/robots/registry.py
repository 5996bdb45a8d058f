"""Robots the dashboard can show: a URDF plus the metadata the project needs.

:func:`get_robot` gives a robot of the registry (``robots/<name>/robot.json``
+ URDFs, the WAM first, and every robot of ``LSDP_ROBOTS_DIR``, see
:mod:`app.robots.meta`; ``lsdp robot add`` writes new ones);
:func:`load_robot` takes any arm's URDF (``--urdf PATH``), with a joint map
(:mod:`app.robots.joint_map`) when the data's names differ from the URDF's.
The :class:`Robot` itself is in :mod:`app.robots.robot`, the strict URDF
reading in :mod:`app.robots.urdf_file`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yourdfpy
from numpy.typing import ArrayLike, NDArray

from app.robots.joint_map import parse_joint_map
from app.robots.meta import ROBOTS_DIR, available_robots, default_mount, read_robot_meta
from app.robots.robot import Robot
from app.robots.urdf_file import load_urdf_model

FloatArray = NDArray[np.float64]

__all__ = [
    "ROBOTS_DIR",
    "Robot",
    "available_robots",
    "get_robot",
    "load_robot",
    "parse_joint_map",
]

_MOUNT_ALIASES = {"sl": "lab", "hanging": "lab", "lab": "lab", "upright": "upright"}


def _as_limits(values: ArrayLike | None, n: int, what: str, path: Path, default: FloatArray) -> FloatArray:
    if values is None:
        return default
    arr = np.asarray(values, dtype=np.float64)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.shape != (n,):
        raise ValueError(f"{path}: {what} must have {n} values (one per joint), got shape {arr.shape}")
    if np.any(np.isnan(arr)):
        raise ValueError(f"{path}: {what} contains NaN")
    return arr


def load_robot(
    urdf_path: str | Path,
    joint_map: Mapping[str, str] | Sequence[str] | str | None = None,
    *,
    name: str | None = None,
    home: ArrayLike | None = None,
    trace_frame: str | None = None,
    velocity_limits: ArrayLike | float | None = None,
    acceleration_limits: ArrayLike | float | None = None,
    aliases: Mapping[str, str] | None = None,
    frames: Mapping[str, str] | None = None,
    postures: Mapping[str, ArrayLike] | None = None,
    mount: str | None = None,
    info: Mapping[str, Any] | None = None,
    load_meshes: bool = True,
) -> Robot:
    """Load any arm's URDF as a :class:`Robot`.

    Parameters
    ----------
    urdf_path : str or Path
        The URDF file; meshes are resolved relative to it (``package://``
        prefixes are searched up the directory tree, as yourdfpy does).
    joint_map : mapping, sequence or str, optional
        Which URDF joint each recording column drives, in recording order:
        ``{"recording name": "urdf joint", ...}`` or a list of URDF joint
        names (or a string for :func:`parse_joint_map`). Default: every
        actuated URDF joint in file order, under its own name.
    name : str, optional
        Robot name (default: the URDF's ``<robot name>``).
    home : array_like, shape (n,), optional
        Home posture, rad (default: zeros clipped into the limits).
    trace_frame : str, optional
        Link (or named frame) to trace (default: where the tool sits below
        the last mapped joint, :func:`_tool_link`: the chain followed down to
        its end or to where it branches, e.g. a hand with two fingers).
    velocity_limits, acceleration_limits : array_like or float, optional
        |q_dot| (rad/s) and |q_ddot| (rad/s^2) bounds for the safety check
        (default: the URDF's ``velocity`` attribute, inf where absent; inf
        acceleration, since URDF has none).
    aliases, frames, postures, mount, info
        Metadata, see :class:`Robot`.
    load_meshes : bool
        Load the visual meshes (needed by viser; not by kinematics).

    Returns
    -------
    Robot

    Raises
    ------
    ValueError
        Missing file, broken XML, a referenced mesh file that does not exist,
        structural errors, or a joint map naming joints the URDF lacks; the
        message names the file and what is wrong.
    """
    path = Path(urdf_path).expanduser().resolve()
    model = load_urdf_model(path, load_meshes=load_meshes)
    actuated = list(model.actuated_joint_names)
    if not actuated:
        raise ValueError(f"{path}: the URDF has no actuated (non-fixed, non-mimic) joints")
    joint_map = parse_joint_map(joint_map) if isinstance(joint_map, str) else joint_map
    if joint_map is None:
        rec_names, urdf_names = list(actuated), list(actuated)
    elif isinstance(joint_map, Mapping):
        rec_names, urdf_names = [str(k) for k in joint_map], [str(v) for v in joint_map.values()]
    else:
        urdf_names = [str(v) for v in joint_map]
        rec_names = list(urdf_names)
    if not urdf_names:
        raise ValueError(f"{path}: the joint map is empty")
    missing = [j for j in urdf_names if j not in actuated]
    if missing:
        all_joints = {j.name: j.type for j in model.robot.joints}
        detail = [
            f"{j!r} ({'a ' + all_joints[j] + ' joint' if j in all_joints else 'no such joint'})" for j in missing
        ]
        raise ValueError(
            f"{path}: joint-name mismatch: the joint map names {', '.join(detail)}; "
            f"the URDF's actuated joints are: {', '.join(actuated)}"
        )
    for names, what in ((urdf_names, "URDF joint"), (rec_names, "recording name")):
        dupes = sorted({j for j in names if names.count(j) > 1})
        if dupes:
            raise ValueError(f"{path}: the joint map uses {what}(s) {dupes} more than once")
    n = len(urdf_names)
    joints = {j.name: j for j in model.robot.joints}
    lower = np.full(n, -np.inf)
    upper = np.full(n, np.inf)
    vel = np.full(n, np.inf)
    for i, jn in enumerate(urdf_names):
        limit = joints[jn].limit
        if limit is None:
            continue
        if joints[jn].type != "continuous":
            lower[i] = -np.inf if limit.lower is None else float(limit.lower)
            upper[i] = np.inf if limit.upper is None else float(limit.upper)
        if limit.velocity is not None and float(limit.velocity) > 0:
            vel[i] = float(limit.velocity)
    bad = [urdf_names[i] for i in range(n) if lower[i] > upper[i]]
    if bad:
        raise ValueError(f"{path}: joint(s) {bad} have lower limit > upper limit")
    home_arr = _as_limits(home, n, "home", path, np.clip(np.zeros(n), lower, upper))
    vel = _as_limits(velocity_limits, n, "velocity_limits", path, vel)
    acc = _as_limits(acceleration_limits, n, "acceleration_limits", path, np.full(n, np.inf))
    frames = dict(frames or {})
    if trace_frame is None:
        trace_frame = _tool_link(model, joints[urdf_names[-1]].child)
    link_names = {link.name for link in model.robot.links}
    for label, link in list(frames.items()) + [("trace_frame", frames.get(trace_frame, trace_frame))]:
        if link not in link_names:
            raise ValueError(f"{path}: {label} names link {link!r}, which the URDF does not define")
    alias_map = {str(k): str(v) for k, v in (aliases or {}).items()}
    for alias, target in alias_map.items():
        if target not in rec_names:
            raise ValueError(f"{path}: alias {alias!r} points to {target!r}, which is not a joint name")
    posture_map = {}
    for key, value in (postures or {}).items():
        posture_map[str(key)] = _as_limits(value, n, f"posture {key!r}", path, np.zeros(n))
    return Robot(
        name=name or model.robot.name or path.stem,
        urdf_path=path,
        urdf=model,
        joint_names=tuple(rec_names),
        urdf_joint_names=tuple(urdf_names),
        home=home_arr,
        lower=lower,
        upper=upper,
        velocity_limits=vel,
        acceleration_limits=acc,
        trace_frame=trace_frame,
        mount=mount,
        aliases=alias_map,
        frames=frames,
        postures=posture_map,
        info={"home_source": "given" if home is not None else "zeros clipped into the limits", **(info or {})},
    )


def _tool_link(model: yourdfpy.URDF, start: str) -> str:
    """The link a tool sits on, below ``start`` (the child of the last driven joint).

    Follows the chain down while each link has exactly one child (flanges,
    ``tool0``, a hand on fixed joints) and stops where it branches (a hand
    with two fingers) or ends. When ``start`` is itself one of several
    children (a finger driven as the last column), the link they branch from.
    """
    kids: dict[str, list[str]] = {}
    parent: dict[str, str] = {}
    for joint in model.robot.joints:
        kids.setdefault(joint.parent, []).append(joint.child)
        parent[joint.child] = joint.parent
    link = start
    if not kids.get(link) and link in parent and len(kids[parent[link]]) > 1:
        return parent[link]
    seen = {link}
    while len(kids.get(link, [])) == 1 and kids[link][0] not in seen:
        link = kids[link][0]
        seen.add(link)
    return link


#: robot.json fields kept in :attr:`Robot.info` (besides the ones :class:`Robot` holds itself)
_INFO_FIELDS = ("description", "home_name", "limits_source", "lab_limits", "dynamics_limits_source",
                "effort_limits", "effort_limits_source", "pd_gains", "inertial_source", "sources",
                "joint_descriptions", "mounts", "default_mount", "collision_matrix", "end_effector", "scenes",
                "acceleration_limits_source", "added_from", "urdf_joint_names", "joint_types", "home_source",
                "acm_samples")


def _limits_or_missing(values: Any, names: Sequence[str]) -> tuple[Any, list[str]]:
    """A robot.json limit list with its ``null`` entries (marked missing) as inf, and the joints missing one."""
    if values is None:
        return np.full(len(names), np.inf), list(names)
    if isinstance(values, list | tuple):
        missing = [str(j) for j, v in zip(names, values, strict=False) if v is None]
        return [np.inf if v is None else v for v in values], missing
    return values, []


def get_robot(name: str = "wam7", mount: str | None = None, *, load_meshes: bool = True) -> Robot:
    """A robot of the registry (``robots/`` and ``LSDP_ROBOTS_DIR``, :mod:`app.robots.meta`).

    Parameters
    ----------
    name : str
        A robot folder's name (``"wam7"``, or one added by ``lsdp robot add``).
    mount : str, optional
        A key of the robot.json's ``urdf`` (the WAM: ``"lab"``, hanging, the
        SL world frame the recordings use, alias ``"sl"``; or ``"upright"``).
        Default: the robot's ``default_mount``.
    load_meshes : bool
        Build the visual geometry (viser needs it; kinematics does not).

    Returns
    -------
    Robot
        A new instance each call (each has its own yourdfpy model). Joints
        whose robot.json acceleration limit is ``null`` (missing: URDF has
        none) get inf and ``info["acceleration_missing"]`` lists them.
    """
    meta_path, meta = read_robot_meta(name)
    folder = meta_path.parent
    urdfs = meta["urdf"]
    if mount is None:
        key = default_mount(meta)
    else:
        key = mount if mount in urdfs else _MOUNT_ALIASES.get(mount, mount)  # "sl" / "hanging": the WAM's lab
    if key not in urdfs:
        raise ValueError(f"robot {name!r} has no mount {mount!r}; mounts: {', '.join(sorted(urdfs))} "
                         f"(default {default_mount(meta)})")
    names = [str(j) for j in meta["joint_names"]]
    acc, acc_missing = _limits_or_missing(meta["acceleration_limits"], names)
    vel, _ = _limits_or_missing(meta["velocity_limits"], names)
    info = {k: meta[k] for k in _INFO_FIELDS if k in meta}
    if acc_missing:
        info["acceleration_missing"] = acc_missing
    try:
        return load_robot(
            folder / urdfs[key],
            joint_map=dict(zip(meta["joint_names"], meta["urdf_joint_names"], strict=True))
            if "urdf_joint_names" in meta else list(meta["joint_names"]),
            name=meta.get("name", name),
            home=meta["home"],
            trace_frame=meta["trace_frame"],
            velocity_limits=vel,
            acceleration_limits=acc,
            aliases=meta.get("aliases"),
            frames=meta.get("frames"),
            postures=meta.get("postures"),
            mount=key,
            info=info,
            load_meshes=load_meshes,
        )
    except ValueError as err:
        raise ValueError(f"robot {name!r} ({meta_path}): {err}") from None
