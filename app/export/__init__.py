"""What leaves the studio: the collision and workspace check, the C++ header, ``lsdp publish``.

Submodules load on first use (trimesh / FCL are not needed to import the package).
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "CollisionReport": "app.export.collision",
    "Contact": "app.export.collision",
    "check_collisions": "app.export.collision",
    "CollisionScene": "app.export.obstacles",
    "Obstacle": "app.export.obstacles",
    "Workspace": "app.export.obstacles",
    "default_scene": "app.export.obstacles",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = sorted(_LAZY)
