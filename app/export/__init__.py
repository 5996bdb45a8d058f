"""What leaves the studio: the collision and workspace check, the C++ header, ``lsdp publish``.

Submodules load on first use (trimesh / FCL are not needed to import the package).
"""

from __future__ import annotations

from app.lazy import lazy_getattr

_LAZY = {
    "CollisionReport": "app.export.collision",
    "Contact": "app.export.collision",
    "check_collisions": "app.export.collision",
    "CollisionScene": "app.export.obstacles",
    "Obstacle": "app.export.obstacles",
    "Workspace": "app.export.obstacles",
    "default_scene": "app.export.obstacles",
}


__getattr__ = lazy_getattr(__name__, _LAZY, globals())


__all__ = sorted(_LAZY)
