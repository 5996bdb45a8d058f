"""Robot models: the registry (``robots/`` plus ``LSDP_ROBOTS_DIR``: the Barrett WAM first, any arm
``lsdp robot add`` brought in, :mod:`app.robots.add`), ad-hoc arms via ``--urdf``, vectorised
forward kinematics from yourdfpy, and the table-tennis table scene asset.

Modules: :mod:`~app.robots.meta` (robot folders, robot.json; cheap), :mod:`~app.robots.registry`
(``get_robot``, ``load_robot``), :mod:`~app.robots.robot` (``Robot``), :mod:`~app.robots.urdf_file`
(strict URDF reading, mesh references), :mod:`~app.robots.joint_map` (``--joint-map``),
:mod:`~app.robots.kinematics`, :mod:`~app.robots.table`.

>>> from app.robots import get_robot
>>> robot = get_robot("wam7", mount="lab")      # doctest: +SKIP
>>> robot.fk_path(q)                             # (N, 3) racket-centre path, SL world  # doctest: +SKIP

The URDF side (yourdfpy, trimesh: seconds to import) loads on first use of one
of its names; :mod:`app.robots.meta` (robot folders, ``robot.json``) is cheap.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from app.lazy import lazy_getattr

from app.robots.meta import ROBOTS_DIR, available_robots, robot_joint_names

if TYPE_CHECKING:
    from app.robots.registry import Robot, get_robot, load_robot, parse_joint_map
    from app.robots.table import BALL_RADIUS, Table, add_table

_LAZY = {
    "Robot": "app.robots.registry",
    "get_robot": "app.robots.registry",
    "load_robot": "app.robots.registry",
    "parse_joint_map": "app.robots.registry",
    "BALL_RADIUS": "app.robots.table",
    "Table": "app.robots.table",
    "add_table": "app.robots.table",
}


__getattr__ = lazy_getattr(__name__, _LAZY, globals(), submodules=(
    "registry", "table", "kinematics", "robot", "urdf_file", "joint_map", "add", "meta"))


__all__ = [
    "BALL_RADIUS",
    "ROBOTS_DIR",
    "Robot",
    "Table",
    "add_table",
    "available_robots",
    "get_robot",
    "load_robot",
    "parse_joint_map",
    "robot_joint_names",
]
