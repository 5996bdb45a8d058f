"""The lsdp-studio dashboard (viser): ``lsdp serve`` runs :func:`app.ui.server.main`.

Modules: :mod:`~app.ui.server` (``Dashboard``, ``main``), :mod:`~app.ui.scene`
(robot, ghost, traces, table, lights, camera), :mod:`~app.ui.playback` (the
player thread), :mod:`~app.ui.recordings` (recordings panel),
:mod:`~app.ui.plots` (per-joint uPlots), :mod:`~app.ui.state` (the clip);
part 2 adds :mod:`~app.ui.training`, :mod:`~app.ui.ranking`,
:mod:`~app.ui.safety`. Importing the package imports none of them (viser is
loaded only when the dashboard is).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Dashboard", "main"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from app.ui import server

        return getattr(server, name)
    raise AttributeError(f"module 'app.ui' has no attribute {name!r}")
