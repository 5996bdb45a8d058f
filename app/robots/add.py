"""``lsdp robot add``: make any arm's URDF a robot of the registry (a folder with robot.json).

:func:`add_robot` copies the URDF and every mesh it references into
``DIR/NAME/`` (``package://``, ``file://``, relative and absolute references
are resolved where the URDF lies; the copies keep their relative layout under
``meshes/`` and the URDF is rewritten to point at them, so the folder works
wherever it is moved), then writes ``robot.json``:

* ``joint_names``: the URDF's actuated joints in file order (mimic and fixed
  joints are not columns), or the ``joints`` given, in that order;
* ``lower`` / ``upper`` / ``velocity_limits`` / ``effort_limits`` from the
  URDF's ``<limit>`` (``null`` where it has none: continuous joints have no
  position limits);
* ``acceleration_limits``: the values given, else ``null`` per joint and
  ``acceleration_limits_source`` saying they are missing (URDF has none):
  the limit check then names them as not checked;
* ``home`` (given, else zeros clipped into the limits, ``home_source`` says
  which), ``trace_frame`` (given, else the deepest link after the last
  joint), ``end_effector`` (what the texts call the tool), ``urdf`` /
  ``mounts`` / ``default_mount`` (one mount, ``base``: the URDF's root at the
  world origin);
* ``collision_matrix``: the pairs the self-collision check leaves out, with
  their reasons, from the ``collision_matrix`` callable the caller passes
  (:func:`app.export.acm.collision_matrix`; robots do not import export).

Nothing is written unless everything worked: the folder is built under a
temporary name beside the target and renamed at the end; an existing robot
of that name is kept unless ``overwrite``.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from lxml import etree

from app.robots.meta import ROBOTS_DIR, robot_dirs
from app.robots.registry import load_robot
from app.robots.robot import Robot
from app.robots.urdf_file import load_urdf_model, mesh_references, resolve_mesh

__all__ = ["AddOptions", "AddResult", "add_robot", "robot_meta"]

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
#: Files a mesh may pull in: OBJ material libraries and textures, COLLADA images.
_SIDE_FILES = {
    ".obj": re.compile(rb"^\s*mtllib\s+(.+?)\s*$", re.M),
    ".mtl": re.compile(rb"^\s*map_\w+\s+(?:-\S+\s+\S+\s+)*(.+?)\s*$", re.M),
    ".dae": re.compile(rb"<init_from>\s*([^<]+?\.(?:png|jpe?g|tga|bmp|tiff?))\s*</init_from>", re.I),
}


@dataclass(frozen=True)
class AddOptions:
    """What ``lsdp robot add`` was asked.

    Attributes
    ----------
    urdf : Path
        The URDF file.
    name : str
        The robot's name (its folder; letters, digits, ``_ . -``).
    joints : sequence of str, optional
        URDF joints that are the data's columns, in column order (default:
        every actuated joint in file order).
    home : sequence of float, optional
        Rest posture, rad (m for prismatic joints), one per joint.
    to : Path, optional
        Directory the robot's folder goes into (default :data:`ROBOTS_DIR`).
    acceleration_limits : sequence of float or float, optional
        |q̈| bounds, rad/s², one per joint or one for all (default: missing).
    trace_frame : str, optional
        Link whose path the dashboard draws.
    end_effector : str
        What the texts call the tool ("end effector", "racket", "gripper").
    samples : int
        Sampled postures of the allowed-collision matrix's "always" rule.
    overwrite : bool
        Replace an existing robot of that name.
    """

    urdf: Path
    name: str
    joints: Sequence[str] | None = None
    home: Sequence[float] | None = None
    to: Path | None = None
    acceleration_limits: Sequence[float] | float | None = None
    trace_frame: str | None = None
    end_effector: str = "end effector"
    samples: int = 2000
    overwrite: bool = False


@dataclass(frozen=True)
class AddResult:
    """What :func:`add_robot` wrote: the folder, its robot.json's content, the copied files, remarks."""

    folder: Path
    meta: dict[str, Any]
    copied: tuple[str, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)


def _json_limits(values: np.ndarray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=np.float64)]


def _side_files(source: Path) -> list[str]:
    """Relative names of the files a mesh refers to (materials, textures), recursively one level."""
    pattern = _SIDE_FILES.get(source.suffix.lower())
    if pattern is None:
        return []
    try:
        data = source.read_bytes()
    except OSError:
        return []
    out = []
    for m in pattern.finditer(data):
        name = m.group(1).decode("utf-8", "replace").strip()
        if name and not name.startswith(("/", "http:", "https:")) and ".." not in Path(name).parts:
            out.append(name)
            out.extend(str(Path(name).parent / s) for s in _side_files(source.parent / name))
    return out


def _copy_meshes(model: Any, urdf: Path, dest: Path) -> tuple[dict[str, str], list[str]]:
    """Copy every referenced mesh under ``dest/meshes``; returns reference -> new relative path, and files."""
    refs = sorted({filename for _, _, filename in mesh_references(model)})
    sources: dict[str, Path] = {}
    missing = []
    for ref in refs:
        path = Path(resolve_mesh(ref, urdf.parent))
        if path.is_file():
            sources[ref] = path.resolve()
        else:
            users = sorted({f"{link} ({kind})" for link, kind, f in mesh_references(model) if f == ref})
            missing.append(f"{ref!r} of {', '.join(users)} (looked for {path})")
    if missing:
        raise ValueError(f"{urdf}: {len(missing)} mesh file(s) not found: " + "; ".join(missing)
                         + "; for package:// references put the package's folder above the URDF or on "
                           "ROS_PACKAGE_PATH")
    if not sources:
        return {}, []
    parents = [str(p.parent) for p in sources.values()]
    root = Path(parents[0]) if len(parents) == 1 else Path(os.path.commonpath(parents))
    rename, copied = {}, []
    for ref, src in sources.items():
        rel = Path("meshes") / src.relative_to(root)
        (dest / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dest / rel)
        copied.append(rel.as_posix())
        rename[ref] = rel.as_posix()
        for side in _side_files(src):
            if (src.parent / side).is_file() and not (dest / rel.parent / side).exists():
                (dest / rel.parent / side).parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(src.parent / side, dest / rel.parent / side)
                copied.append((rel.parent / side).as_posix())
    return rename, copied


def _rewrite_urdf(urdf: Path, rename: dict[str, str], out: Path) -> None:
    tree = etree.parse(str(urdf))
    for mesh in tree.getroot().iter("mesh"):
        ref = mesh.get("filename")
        if ref in rename:
            mesh.set("filename", rename[ref])
    tree.write(str(out), xml_declaration=True, encoding="utf-8", pretty_print=True)


def robot_meta(robot: Robot, opts: AddOptions, urdf_file: str, source: Path) -> dict[str, Any]:
    """The robot.json of an added robot (without its collision matrix)."""
    n = robot.n_joints
    joints = {j.name: j for j in robot.urdf.robot.joints}
    effort = [float(joints[j].limit.effort) if joints[j].limit is not None and joints[j].limit.effort
              else None for j in robot.urdf_joint_names]
    acc = _json_limits(robot.acceleration_limits) if opts.acceleration_limits is not None else [None] * n
    meta: dict[str, Any] = {
        "name": opts.name,
        "description": f"{robot.urdf.robot.name or opts.name}, added from {source.name} by lsdp robot add",
        "urdf": {"base": urdf_file},
        "default_mount": "base",
        "mounts": {"base": "as in the URDF: its root link at the world origin, z up"},
        "joint_names": list(robot.joint_names),
        "joint_types": {j: joints[j].type for j in robot.urdf_joint_names},
        "home": [float(v) for v in robot.home],
        "home_source": "given" if opts.home is not None else "zeros clipped into the limits",
        "lower": _json_limits(robot.lower),
        "upper": _json_limits(robot.upper),
        "limits_source": f"URDF <limit> of {source.name}",
        "velocity_limits": _json_limits(robot.velocity_limits),
        "acceleration_limits": acc,
        "acceleration_limits_source": "given to lsdp robot add" if opts.acceleration_limits is not None
        else "missing: a URDF has no acceleration limits (lsdp robot add --acc-limits); not checked",
        "effort_limits": effort,
        "trace_frame": robot.trace_frame,
        "frames": {},
        "end_effector": opts.end_effector,
        "added_from": {"urdf": str(source), "sha256": hashlib.sha256(source.read_bytes()).hexdigest()},
    }
    return meta


def add_robot(opts: AddOptions, *,
              collision_matrix: Callable[[Robot, int, bool], tuple[list[dict[str, str]], list[str]]] | None = None,
              ) -> AddResult:
    """Add a robot to the registry (see the module docstring).

    Parameters
    ----------
    opts : AddOptions
    collision_matrix : callable, optional
        ``collision_matrix(robot, samples, home_given)`` -> the robot.json
        ``collision_matrix`` list and notes for the user (e.g. pairs touching
        in a guessed home); ValueError when the URDF has no collision
        geometry (then the robot is added without a matrix, with a note:
        its exports will fail the collision check until it has one).

    Returns
    -------
    AddResult

    Raises
    ------
    ValueError
        A bad name, an existing robot (without ``overwrite``), a URDF that
        does not load, a mesh file not found, joints or a home that do not fit.
    """
    if not _NAME.match(opts.name):
        raise ValueError(f"robot name {opts.name!r}: expected letters, digits, '_', '.', '-' (at most 64), "
                         "starting with a letter or digit")
    source = Path(opts.urdf).expanduser().resolve()
    model = load_urdf_model(source, load_meshes=False)
    to = Path(opts.to).expanduser() if opts.to is not None else ROBOTS_DIR
    final = to / opts.name
    if final.exists() and not opts.overwrite:
        raise ValueError(f"{final} exists; choose another --name or pass --force to replace it")
    to.mkdir(parents=True, exist_ok=True)
    notes: list[str] = []
    tmp = Path(tempfile.mkdtemp(prefix=f".{opts.name}.", dir=to))
    try:
        rename, copied = _copy_meshes(model, source, tmp)
        urdf_file = f"{opts.name}.urdf"
        _rewrite_urdf(source, rename, tmp / urdf_file)
        robot = load_robot(tmp / urdf_file, list(opts.joints) if opts.joints else None, name=opts.name,
                           home=opts.home, trace_frame=opts.trace_frame,
                           acceleration_limits=opts.acceleration_limits, load_meshes=False)
        meta = robot_meta(robot, opts, urdf_file, source)
        if opts.home is None:
            notes.append("home: zeros clipped into the limits (give --home for the arm's rest posture; "
                         "only a given home makes pairs touching there 'default')")
        if opts.acceleration_limits is None:
            notes.append("acceleration limits missing (a URDF has none): exports name them as not checked; "
                         "give --acc-limits")
        if collision_matrix is not None:
            try:
                meta["collision_matrix"], matrix_notes = collision_matrix(robot, opts.samples, opts.home is not None)
                meta["acm_samples"] = int(opts.samples)
                notes.extend(matrix_notes)
            except ValueError as err:
                notes.append(f"no collision matrix: {err}; exports of this robot fail the collision check "
                             "(or use --no-collision)")
        (tmp / "robot.json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")
        if final.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{opts.name}.old.", dir=to))
            final.rename(old / opts.name)
            tmp.rename(final)
            shutil.rmtree(old, ignore_errors=True)
        else:
            tmp.rename(final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if all(final.parent.resolve() != d.resolve() for d in robot_dirs()):
        notes.append(f"{to} is not robots/: add it to LSDP_ROBOTS_DIR to use --robot {opts.name}")
    return AddResult(final, meta, tuple(copied), tuple(notes))
