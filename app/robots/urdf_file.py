"""Reading a URDF file strictly: well-formed XML, a sound link/joint tree, mesh files that exist.

:func:`load_urdf_model` is the one way the project opens a URDF with yourdfpy
(:func:`app.robots.load_robot`, the ghost viewer's :meth:`Robot.fresh_urdf`,
``lsdp robot add``); every problem is a ValueError naming the file and what
is wrong, never a yourdfpy traceback. :func:`resolve_mesh` finds the file a
mesh reference means (``package://pkg/...``, ``file://``, relative or
absolute paths), as yourdfpy does.
"""

from __future__ import annotations

import os
from pathlib import Path

import yourdfpy
from lxml import etree

__all__ = ["load_urdf_model", "mesh_references", "resolve_mesh"]


def resolve_mesh(filename: str, urdf_dir: str | Path) -> str:
    """The file a URDF mesh reference means, resolved the way yourdfpy does.

    Parameters
    ----------
    filename : str
        The ``<mesh filename>`` attribute (``package://pkg/meshes/a.stl``,
        ``file:///abs/a.stl``, ``meshes/a.stl``, ``/abs/a.stl``).
    urdf_dir : str or Path
        The URDF file's folder: relative references start there;
        ``package://`` references are searched up its parent folders, then
        in the directories of ``ROS_PACKAGE_PATH``.

    Returns
    -------
    str
        A path (which may not exist: the caller checks).
    """
    found = str(yourdfpy.filename_handler_magic(filename, dir=str(urdf_dir)))
    if not os.path.isfile(found) and filename.startswith("package://"):
        rest = filename[len("package://"):]
        for root in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
            if root and os.path.isfile(os.path.join(root, rest)):
                return os.path.join(root, rest)
    return found


def mesh_references(model: yourdfpy.URDF) -> list[tuple[str, str, str]]:
    """Every mesh reference of a model: ``(link, "visual" | "collision", filename)``."""
    out = []
    for link in model.robot.links:
        for kind, items in (("visual", link.visuals), ("collision", link.collisions)):
            for item in items:
                mesh = item.geometry.mesh if item.geometry is not None else None
                if mesh is not None:
                    out.append((link.name, kind, str(mesh.filename)))
    return out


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
    return [f"link {link!r} {kind} mesh {filename!r} not found"
            for link, kind, filename in mesh_references(model)
            if (collision or kind == "visual") and not os.path.isfile(resolve_mesh(filename, path.parent))]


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


def load_urdf_model(path: Path, *, load_meshes: bool = True, load_collision_meshes: bool = False) -> yourdfpy.URDF:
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
            filename_handler=lambda fname: resolve_mesh(fname, path.parent),
        )
    except Exception as err:
        raise ValueError(f"{path}: yourdfpy cannot build this URDF ({type(err).__name__}: {err})") from None
