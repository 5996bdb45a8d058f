"""The robot folders and their ``robot.json`` metadata, without loading a URDF.

Importing this module costs nothing (no yourdfpy / trimesh), so the command
line can check a file's joint count against a robot in milliseconds;
:func:`app.robots.get_robot` reads the same metadata here.

Where robots are found
----------------------
Every folder of ``robots/`` (the project's own, :data:`ROBOTS_DIR`) holding a
``robot.json``, **plus** the folders of every directory listed in the
environment variable ``LSDP_ROBOTS_DIR`` (several separated by ``os.pathsep``,
``:`` on Linux). The environment is read at each call. A robot name found in
an ``LSDP_ROBOTS_DIR`` directory takes precedence over a built-in robot of
the same name (the first directory listed wins), so a lab can keep its own
variant of a robot without editing the project.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = [
    "REQUIRED_FIELDS",
    "ROBOTS_DIR",
    "available_robots",
    "default_mount",
    "read_robot_meta",
    "robot_dirs",
    "robot_folder",
    "robot_joint_names",
    "unknown_robot_hint",
]

#: Where the project's own robots live (``robots/<name>/robot.json``); more
#: directories are added (not substituted) with ``LSDP_ROBOTS_DIR``.
ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"

#: Fields every robot.json must have (README "Bring your own robot" lists them all).
REQUIRED_FIELDS = ("urdf", "joint_names", "home", "velocity_limits", "acceleration_limits", "trace_frame")


def robot_dirs() -> list[Path]:
    """Directories searched for robots, in precedence order: ``LSDP_ROBOTS_DIR`` entries, then :data:`ROBOTS_DIR`."""
    extra = [Path(p).expanduser() for p in os.environ.get("LSDP_ROBOTS_DIR", "").split(os.pathsep) if p.strip()]
    out: list[Path] = []
    for d in [*extra, ROBOTS_DIR]:
        if d not in out:
            out.append(d)
    return out


def _folders() -> dict[str, Path]:
    found: dict[str, Path] = {}
    for d in robot_dirs():
        if not d.is_dir():
            continue
        for p in sorted(d.iterdir()):
            if p.name not in found and not p.name.startswith(".") and (p / "robot.json").is_file():
                found[p.name] = p
    return found


def available_robots() -> list[str]:
    """Names of every robot found (see the module docstring), sorted."""
    return sorted(_folders())


def robot_folder(name: str) -> Path:
    """The folder of robot ``name`` (ValueError naming the available robots if there is none)."""
    folder = _folders().get(name)
    if folder is None:
        raise ValueError(unknown_robot_hint(name))
    return folder


def unknown_robot_hint(name: str) -> str:
    """The message for an unknown robot name: where it was looked for and what exists."""
    known = ", ".join(available_robots()) or "none"
    dirs = ", ".join(str(d) for d in robot_dirs())
    return (f"unknown robot {name!r} (looked in {dirs}); available robots: {known}; add one with "
            f"'lsdp robot add URDF --name {name}', give a URDF with --urdf PATH, or --robot none "
            "to skip the robot")


def read_robot_meta(name: str) -> tuple[Path, dict[str, Any]]:
    """``(path, metadata)`` of robot ``name``'s ``robot.json``.

    Raises
    ------
    ValueError
        No such robot (naming the available ones), the file is not a JSON
        object, or a required field (:data:`REQUIRED_FIELDS`) is missing.
    """
    meta_path = robot_folder(name) / "robot.json"
    try:
        meta = json.loads(meta_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{meta_path}: not valid JSON ({err})") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"{meta_path}: cannot read ({err})") from None
    if not isinstance(meta, dict):
        raise ValueError(f"{meta_path}: expected a JSON object, got {type(meta).__name__}")
    missing = [k for k in REQUIRED_FIELDS if k not in meta]
    if missing:
        raise ValueError(f"{meta_path}: missing field(s) {', '.join(missing)} (see README, 'Bring your own "
                         "robot'; 'lsdp robot add URDF --name NAME' writes a complete robot.json)")
    if not isinstance(meta["urdf"], dict) or not meta["urdf"]:
        raise ValueError(f"{meta_path}: field 'urdf' must map a mount name to a URDF file, "
                         f"e.g. {{\"base\": \"{name}.urdf\"}}")
    return meta_path, meta


def default_mount(meta: dict[str, Any]) -> str:
    """The mount used when none is asked for: ``default_mount``, else the first of ``urdf``."""
    mount = meta.get("default_mount")
    return str(mount) if mount else str(next(iter(meta["urdf"])))


def robot_joint_names(name: str) -> tuple[str, ...]:
    """Joint names of robot ``name`` in recording order (from its robot.json)."""
    _, meta = read_robot_meta(name)
    return tuple(str(n) for n in meta["joint_names"])
