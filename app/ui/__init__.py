"""The lsdp-studio dashboard (viser): ``lsdp serve`` runs :func:`app.ui.server.main`.

Layout: :mod:`~app.ui.server` (``Dashboard``: one per server, ``main``),
:mod:`~app.ui.context` (``AppContext``: what every tab shares — store, jobs,
robot, notifications, store poller, panel registry), :mod:`~app.ui.view`
(``ClientView``: one per browser tab — selection, playback, ghost, its GUI
and scene), :mod:`~app.ui.scene` (``World`` shared, ``RobotScene`` per view),
:mod:`~app.ui.playback` (player thread), :mod:`~app.ui.clips` (what a view
plays), :mod:`~app.ui.plots` (per-joint uPlots), :mod:`~app.ui.recordings`,
:mod:`~app.ui.training` (+ :mod:`~app.ui.train_settings`,
:mod:`~app.ui.runs_table`), :mod:`~app.ui.ranking`, :mod:`~app.ui.safety`.
Panels receive a view and never import the server module. Importing the
package imports none of them (viser is loaded only when the dashboard is).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Dashboard", "main"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from app.ui import server

        return getattr(server, name)
    raise AttributeError(f"module 'app.ui' has no attribute {name!r}")
