"""The project's robot folders and their ``robot.json`` metadata, without loading a URDF.

Importing this module costs nothing (no yourdfpy / trimesh), so the command
line can check a file's joint count against a robot in milliseconds;
:func:`app.robots.get_robot` reads the same metadata here.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["ROBOTS_DIR", "available_robots", "read_robot_meta", "robot_joint_names"]

#: Where the project's own robots live (``robots/<name>/robot.json``);
#: override with the environment variable ``LSDP_ROBOTS_DIR``.
ROBOTS_DIR = Path(os.environ.get("LSDP_ROBOTS_DIR", Path(__file__).resolve().parents[2] / "robots"))


def available_robots() -> list[str]:
    """Names of the project's own robots (folders of :data:`ROBOTS_DIR` with a robot.json)."""
    if not ROBOTS_DIR.is_dir():
        return []
    return sorted(p.name for p in ROBOTS_DIR.iterdir() if (p / "robot.json").is_file())


def read_robot_meta(name: str) -> tuple[Path, dict[str, Any]]:
    """``(path, metadata)`` of ``robots/<name>/robot.json``.

    Raises
    ------
    ValueError
        No such robot (naming the available ones), or the file is not JSON.
    """
    meta_path = ROBOTS_DIR / name / "robot.json"
    if not meta_path.is_file():
        known = ", ".join(available_robots()) or "none"
        raise ValueError(f"unknown robot {name!r}: no {meta_path}; available robots: {known}")
    try:
        return meta_path, json.loads(meta_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as err:
        raise ValueError(f"{meta_path}: not valid JSON ({err})") from None


def robot_joint_names(name: str) -> tuple[str, ...]:
    """Joint names of robot ``name`` in recording order (from its robot.json)."""
    meta_path, meta = read_robot_meta(name)
    try:
        return tuple(str(n) for n in meta["joint_names"])
    except KeyError as err:
        raise ValueError(f"{meta_path}: missing field {err}") from None
