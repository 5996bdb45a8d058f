"""Robots the dashboard can show: a URDF plus the metadata the project needs.

A :class:`Robot` is a yourdfpy model plus its joint names in recording order,
home posture, position / velocity / acceleration limits (used by the safety
check) and the frame whose path the dashboard draws. :func:`get_robot` gives
the robots this project authors (``robots/<name>/robot.json`` + URDFs, the
WAM first); :func:`load_robot` takes any arm's URDF (``--urdf PATH``), with a
joint-name map when the recording's names differ from the URDF's.

Forward kinematics is yourdfpy's model: :meth:`Robot.fk_path` composes the
parsed joint origins and axes batched over a whole trajectory
(:mod:`app.robots.kinematics`), and agrees with ``URDF.update_cfg`` /
``URDF.get_transform`` to machine precision.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yourdfpy
from lxml import etree
from numpy.typing import ArrayLike, NDArray

from app.robots.kinematics import FrameChain, compile_chain
from app.robots.meta import ROBOTS_DIR, available_robots, read_robot_meta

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


@dataclass(eq=False)
class Robot:
    """A robot arm: a yourdfpy model plus the metadata the project uses.

    Attributes
    ----------
    name : str
        Short name (``"wam7"`` or the URDF's robot name).
    urdf_path : Path
        The URDF file.
    urdf : yourdfpy.URDF
        The loaded model (with its visual scene for viser's ``ViserUrdf``).
        ``ViserUrdf.update_cfg`` mutates it: give a second viewer (the ghost)
        its own copy from :meth:`fresh_urdf`.
    joint_names : tuple of str, length n
        Joint names in recording order (the columns of ``q``).
    urdf_joint_names : tuple of str, length n
        The URDF joint driven by each column (equal to ``joint_names``
        unless a joint map renamed them).
    home : ndarray, shape (n,)
        Home / rest posture, rad.
    lower, upper : ndarray, shape (n,)
        Position limits, rad (m for prismatic joints); +-inf when unlimited.
    velocity_limits : ndarray, shape (n,)
        Bounds on |q_dot|, rad/s (inf when unknown).
    acceleration_limits : ndarray, shape (n,)
        Bounds on |q_ddot|, rad/s^2 (inf when unknown).
    trace_frame : str
        The link whose path :meth:`fk_path` gives by default (the racket
        centre for the WAM).
    mount : str or None
        ``"lab"`` / ``"upright"`` for the project's robots, else None.
    aliases : dict of str to str
        Other names of the joints (e.g. SL's ``SFE`` ... ``WAA`` and
        ``J1`` ... ``J7``) -> the name in ``joint_names``.
    frames : dict of str to str
        Named frames -> link names (``"racket"``, ``"holder"``, ...).
    postures : dict of str to ndarray
        Named postures, rad.
    info : dict
        Anything else from the metadata (limit sources, lab limits, ...).
    """

    name: str
    urdf_path: Path
    urdf: yourdfpy.URDF
    joint_names: tuple[str, ...]
    urdf_joint_names: tuple[str, ...]
    home: FloatArray
    lower: FloatArray
    upper: FloatArray
    velocity_limits: FloatArray
    acceleration_limits: FloatArray
    trace_frame: str
    mount: str | None = None
    aliases: dict[str, str] = field(default_factory=dict)
    frames: dict[str, str] = field(default_factory=dict)
    postures: dict[str, FloatArray] = field(default_factory=dict)
    info: dict[str, Any] = field(default_factory=dict)
    _cfg_columns: NDArray[np.intp] = field(init=False, repr=False)
    _cfg_base: FloatArray = field(init=False, repr=False)
    _chains: dict[str, FrameChain] = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        names = list(self.urdf.actuated_joint_names)
        dof = [int(i[0]) for i in self.urdf.actuated_dof_indices]
        index = {n: dof[i] for i, n in enumerate(names)}
        self._cfg_columns = np.array([index[n] for n in self.urdf_joint_names], dtype=np.intp)
        # actuated URDF joints no recording column drives stay at 0 (clipped into their limits)
        base = np.zeros(int(self.urdf.num_dofs))
        for joint, col in zip(self.urdf.actuated_joints, dof, strict=True):
            if joint.limit is not None and joint.type != "continuous":
                lo = -np.inf if joint.limit.lower is None else joint.limit.lower
                hi = np.inf if joint.limit.upper is None else joint.limit.upper
                base[col] = float(np.clip(0.0, lo, hi))
        self._cfg_base = base

    # ------------------------------------------------------------------ joints
    @property
    def n_joints(self) -> int:
        """Number of joints n (columns of a recording)."""
        return len(self.joint_names)

    def check_joint_count(self, n: int, source: str = "recording") -> None:
        """Raise ValueError unless ``n`` equals the robot's joint count.

        Parameters
        ----------
        n : int
            Number of joint columns in the data.
        source : str
            What the data is (a file name, ``"recording 3"``, ...), for the message.
        """
        if int(n) != self.n_joints:
            raise ValueError(
                f"{source} has {int(n)} joint column(s) but robot {self.name!r} has "
                f"{self.n_joints} joints ({', '.join(self.joint_names)}); load a matching "
                f"robot with --urdf PATH (and a joint map if the names differ)"
            )

    def joint_index(self, name: str) -> int:
        """Column of a joint given its name, URDF name or alias (ValueError if unknown)."""
        if name in self.joint_names:
            return self.joint_names.index(name)
        if name in self.urdf_joint_names:
            return self.urdf_joint_names.index(name)
        if name in self.aliases:
            return self.joint_names.index(self.aliases[name])
        known = list(self.joint_names) + sorted(set(self.aliases) - set(self.joint_names))
        raise ValueError(f"robot {self.name!r} has no joint {name!r}; known names: {', '.join(known)}")

    def limits_for(
        self, names: Sequence[str], source: str = "primitive"
    ) -> tuple[tuple[str, ...], dict[str, NDArray[np.float64]], bool]:
        """The robot's limits in the column order of data named ``names``.

        Used by every limit check (``lsdp export``, the dashboard's Export tab)
        so that a primitive whose joints are the robot's in another order is
        checked against the right joint's limits.

        Parameters
        ----------
        names : sequence of str, length n
            The data's joint names (robot names, URDF names or aliases).
        source : str
            For error messages.

        Returns
        -------
        joint_names : tuple of str
            The robot's names of the n columns.
        limits : dict
            :func:`app.core.metrics.check_limits` keywords ``lower``, ``upper``
            [rad], ``vel_limits`` [rad/s], ``acc_limits`` [rad/s²], each (n,),
            in the data's column order.
        by_name : bool
            False when the names are not the robot's (e.g. ``q1 …``): the
            columns are then taken in the robot's joint order.

        Raises
        ------
        ValueError
            When the joint count differs from the robot's.
        """
        self.check_joint_count(len(names), source)
        try:
            cols = np.array([self.joint_index(str(n)) for n in names], dtype=np.intp)
            by_name = len(set(cols.tolist())) == len(cols)
        except ValueError:
            by_name = False
        if not by_name:
            cols = np.arange(self.n_joints, dtype=np.intp)
        limits = {
            "lower": np.asarray(self.lower, dtype=np.float64)[cols],
            "upper": np.asarray(self.upper, dtype=np.float64)[cols],
            "vel_limits": np.abs(np.asarray(self.velocity_limits, dtype=np.float64))[cols],
            "acc_limits": np.abs(np.asarray(self.acceleration_limits, dtype=np.float64))[cols],
        }
        return tuple(self.joint_names[c] for c in cols), limits, by_name

    def column_order(self, names: Sequence[str], source: str = "recording") -> NDArray[np.intp]:
        """Indices that put a recording's columns into the robot's joint order.

        Parameters
        ----------
        names : sequence of str, length n
            The recording's column names (robot names, URDF names or aliases).
        source : str
            For error messages.

        Returns
        -------
        ndarray of int, shape (n,)
            ``q[:, order]`` has the columns in ``joint_names`` order.
        """
        self.check_joint_count(len(names), source)
        try:
            cols = [self.joint_index(str(n)) for n in names]
        except ValueError as err:
            raise ValueError(f"{source}: {err}") from None
        if len(set(cols)) != len(cols):
            raise ValueError(f"{source}: joint names {list(names)} name the same joint twice")
        order = np.empty(len(cols), dtype=np.intp)
        order[cols] = np.arange(len(cols))
        return order

    def within_limits(self, q: ArrayLike, margin: float = 0.0) -> NDArray[np.bool_]:
        """Per-sample, per-joint test ``lower + margin <= q <= upper - margin``, shape like q."""
        q = self._as_q(q)
        return (q >= self.lower + margin) & (q <= self.upper - margin)

    # -------------------------------------------------------------- kinematics
    def urdf_cfg(self, q: ArrayLike) -> FloatArray:
        """Map joint values in recording order to yourdfpy's actuated order.

        Parameters
        ----------
        q : array_like, shape (n,) or (N, n)
            Joint values, rad.

        Returns
        -------
        ndarray, shape (n_cfg,) or (N, n_cfg)
            For ``URDF.update_cfg`` and ``ViserUrdf.update_cfg``
            (``get_actuated_joint_names()`` order).
        """
        arr = self._as_q(q)
        out = np.broadcast_to(self._cfg_base, arr.shape[:-1] + self._cfg_base.shape).copy()
        out[..., self._cfg_columns] = arr
        return out

    def resolve_frame(self, frame: str | None = None) -> str:
        """Link name of ``frame`` (a link name or a named frame; None = trace frame)."""
        frame = self.trace_frame if frame is None else frame
        return self.frames.get(frame, frame)

    def fk_transforms(self, q: ArrayLike, frame: str | None = None) -> FloatArray:
        """Transforms of a frame over a trajectory, in the URDF's root (world) frame.

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)
            Joint values in recording order, rad.
        frame : str, optional
            Link or named frame; default :attr:`trace_frame`.

        Returns
        -------
        ndarray, shape (N, 4, 4) or (4, 4)
            Homogeneous transforms, metres.
        """
        link = self.resolve_frame(frame)
        chain = self._chains.get(link)
        if chain is None:
            chain = compile_chain(self.urdf, link)
            self._chains[link] = chain
        arr = self._as_q(q)
        out = chain.transforms(self.urdf_cfg(arr.reshape(-1, self.n_joints)))
        return out[0] if arr.ndim == 1 else out

    def fk_path(self, q: ArrayLike, frame: str | None = None) -> FloatArray:
        """Path of a frame's origin over a trajectory (vectorised).

        Parameters
        ----------
        q : array_like, shape (N, n) or (n,)
            Joint values in recording order, rad.
        frame : str, optional
            Link or named frame; default :attr:`trace_frame` (racket centre).

        Returns
        -------
        ndarray, shape (N, 3) or (3,)
            Positions in the URDF's root (world) frame, metres.
        """
        return self.fk_transforms(q, frame)[..., :3, 3]

    def fresh_urdf(self, load_meshes: bool = True) -> yourdfpy.URDF:
        """A new, independent yourdfpy model of the same file (e.g. for a ghost viewer)."""
        return _load_yourdfpy(self.urdf_path, load_meshes=load_meshes)

    def _as_q(self, q: ArrayLike) -> FloatArray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.ndim not in (1, 2) or arr.shape[-1] != self.n_joints:
            raise ValueError(
                f"joint values must have shape (N, {self.n_joints}) or ({self.n_joints},) "
                f"for robot {self.name!r}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"joint values for robot {self.name!r} contain NaN or inf")
        return arr


# ---------------------------------------------------------------------- loading
def _check_xml(path: Path) -> None:
    """Strictly parse the file; ValueError naming the file and the XML problem."""
    try:
        root = etree.parse(str(path), parser=etree.XMLParser(remove_blank_text=True)).getroot()
    except etree.XMLSyntaxError as err:
        line = f"line {err.lineno}: " if getattr(err, "lineno", None) else ""
        raise ValueError(f"{path}: broken URDF, not well-formed XML ({line}{err.msg})") from None
    except OSError as err:
        raise ValueError(f"{path}: cannot read URDF ({err})") from None
    tag = etree.QName(root).localname if isinstance(root.tag, str) else str(root.tag)
    if tag != "robot":
        raise ValueError(f"{path}: not a URDF, the root element is <{tag}>, expected <robot>")


def _mesh_problems(model: yourdfpy.URDF, path: Path, collision: bool) -> list[str]:
    """Mesh references that do not resolve to an existing file."""
    problems = []
    for link in model.robot.links:
        groups = [("visual", link.visuals)] + ([("collision", link.collisions)] if collision else [])
        for kind, items in groups:
            for item in items:
                mesh = item.geometry.mesh if item.geometry is not None else None
                if mesh is None:
                    continue
                resolved = yourdfpy.filename_handler_magic(mesh.filename, dir=str(path.parent))
                if not os.path.isfile(resolved):
                    problems.append(f"link {link.name!r} {kind} mesh {mesh.filename!r} not found")
    return problems


def _structure_problems(model: yourdfpy.URDF) -> list[str]:
    robot = model.robot
    links = [link.name for link in robot.links]
    problems = []
    if not links:
        problems.append("it has no <link>")
    seen: set[str] = set()
    for name in links:
        if name in seen:
            problems.append(f"link {name!r} is defined twice")
        seen.add(name)
    children: dict[str, str] = {}
    for joint in robot.joints:
        for role, link in (("parent", joint.parent), ("child", joint.child)):
            if link not in seen:
                problems.append(f"joint {joint.name!r} names {role} link {link!r}, which is not defined")
        if joint.child in children:
            problems.append(f"link {joint.child!r} is the child of joints {children[joint.child]!r} and {joint.name!r}")
        children[joint.child] = joint.name
        if joint.type in ("revolute", "prismatic") and joint.limit is None:
            problems.append(f"{joint.type} joint {joint.name!r} has no <limit>")
    roots = [name for name in links if name not in children]
    if links and len(roots) != 1:
        problems.append(f"expected one root link, found {len(roots)}: {roots}")
    return problems


def _load_yourdfpy(path: Path, *, load_meshes: bool = True, load_collision_meshes: bool = False) -> yourdfpy.URDF:
    """Load with yourdfpy after strict checks; every problem is a ValueError naming the file."""
    path = Path(path).expanduser()
    if not path.is_file():
        raise ValueError(f"{path}: URDF file not found")
    _check_xml(path)
    try:
        bare = yourdfpy.URDF.load(str(path), build_scene_graph=False, load_meshes=False)
    except Exception as err:  # yourdfpy raises assorted types for malformed elements
        raise ValueError(f"{path}: yourdfpy cannot parse this URDF ({type(err).__name__}: {err})") from None
    problems = _structure_problems(bare)
    if load_meshes or load_collision_meshes:
        problems += _mesh_problems(bare, path, collision=load_collision_meshes)
    if problems:
        raise ValueError(f"{path}: bad URDF: " + "; ".join(problems))
    try:
        return yourdfpy.URDF(
            robot=bare.robot,
            build_scene_graph=True,
            load_meshes=load_meshes,
            build_collision_scene_graph=load_collision_meshes,
            load_collision_meshes=load_collision_meshes,
            filename_handler=lambda fname: yourdfpy.filename_handler_magic(fname, dir=str(path.parent)),
        )
    except Exception as err:
        raise ValueError(f"{path}: yourdfpy cannot build this URDF ({type(err).__name__}: {err})") from None


def parse_joint_map(spec: str | Mapping[str, str] | Sequence[str] | None) -> dict[str, str] | list[str] | None:
    """Parse a ``--joint-map`` option.

    Parameters
    ----------
    spec : str, mapping, sequence or None
        ``"rec_a=urdf_a,rec_b=urdf_b"`` (recording name = URDF joint name, in
        recording order), ``"urdf_a,urdf_b"`` (URDF joint names in recording
        order), a path to a JSON file holding either form, or an already
        parsed mapping / sequence.

    Returns
    -------
    dict, list or None
        What :func:`load_robot` accepts as ``joint_map``.
    """
    if spec is None or isinstance(spec, Mapping):
        return None if spec is None else {str(k): str(v) for k, v in spec.items()}
    if not isinstance(spec, str):
        return [str(s) for s in spec]
    text = spec.strip()
    if text.endswith(".json") or (os.path.sep in text and Path(text).is_file()):
        try:
            data = json.loads(Path(text).read_text(encoding="utf-8"))
        except (OSError, json.JSONDecodeError) as err:
            raise ValueError(f"{text}: cannot read the joint map ({err})") from None
        if not isinstance(data, (dict, list)):
            raise ValueError(f"{text}: a joint map must be a JSON object or list, got {type(data).__name__}")
        return parse_joint_map(data)  # type: ignore[arg-type]
    items = [s.strip() for s in text.split(",") if s.strip()]
    if not items:
        raise ValueError("empty joint map: expected 'recording_name=urdf_joint,...' or 'urdf_joint,...'")
    if all("=" in s for s in items):
        pairs = [s.split("=", 1) for s in items]
        return {a.strip(): b.strip() for a, b in pairs}
    if any("=" in s for s in items):
        raise ValueError(f"joint map {spec!r}: mix of 'a=b' and plain names; use one form")
    return items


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
        Link (or named frame) to trace (default: the deepest link of the
        chain that drives the last mapped joint).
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
    model = _load_yourdfpy(path, load_meshes=load_meshes)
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
        trace_frame = _deepest_link(model, joints[urdf_names[-1]].child)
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
        info=dict(info or {}),
    )


def _deepest_link(model: yourdfpy.URDF, start: str) -> str:
    """The link farthest (in joints) below ``start``; ``start`` itself if it is a leaf."""
    kids: dict[str, list[str]] = {}
    for joint in model.robot.joints:
        kids.setdefault(joint.parent, []).append(joint.child)
    best, best_depth = start, 0
    stack = [(start, 0)]
    while stack:
        link, depth = stack.pop()
        if depth > best_depth:
            best, best_depth = link, depth
        stack.extend((child, depth + 1) for child in kids.get(link, []))
    return best


def get_robot(name: str = "wam7", mount: str = "lab", *, load_meshes: bool = True) -> Robot:
    """One of the project's own robots.

    Parameters
    ----------
    name : str
        A folder of ``robots/`` (``"wam7"``).
    mount : str
        ``"lab"`` (hanging, the SL world frame the recordings use; alias
        ``"sl"``) or ``"upright"``.
    load_meshes : bool
        Build the visual geometry (viser needs it; kinematics does not).

    Returns
    -------
    Robot
        A new instance each call (each has its own yourdfpy model).
    """
    meta_path, meta = read_robot_meta(name)
    folder = meta_path.parent
    key = _MOUNT_ALIASES.get(mount)
    urdfs = meta.get("urdf", {})
    if key is None or key not in urdfs:
        raise ValueError(f"robot {name!r} has no mount {mount!r}; mounts: {', '.join(sorted(urdfs))}")
    try:
        info = {k: meta[k] for k in ("description", "home_name", "limits_source", "lab_limits",
                                     "dynamics_limits_source", "effort_limits", "pd_gains", "sources",
                                     "joint_descriptions", "mounts") if k in meta}
        return load_robot(
            folder / urdfs[key],
            joint_map=list(meta["joint_names"]),
            name=meta.get("name", name),
            home=meta["home"],
            trace_frame=meta["trace_frame"],
            velocity_limits=meta["velocity_limits"],
            acceleration_limits=meta["acceleration_limits"],
            aliases=meta.get("aliases"),
            frames=meta.get("frames"),
            postures=meta.get("postures"),
            mount=key,
            info=info,
            load_meshes=load_meshes,
        )
    except KeyError as err:
        raise ValueError(f"{meta_path}: missing field {err}") from None
