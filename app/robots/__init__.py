"""Robot models: the project's own URDFs (the Barrett WAM first), any arm via ``--urdf``,
vectorised forward kinematics from yourdfpy, and the table-tennis table scene asset.

>>> from app.robots import get_robot
>>> robot = get_robot("wam7", mount="lab")      # doctest: +SKIP
>>> robot.fk_path(q)                             # (N, 3) racket-centre path, SL world  # doctest: +SKIP
"""

from app.robots.registry import (
    ROBOTS_DIR,
    Robot,
    available_robots,
    get_robot,
    load_robot,
    parse_joint_map,
)
from app.robots.table import BALL_RADIUS, Table, add_table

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
]
