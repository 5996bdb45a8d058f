"""The lsdp-studio dashboard (viser): ``lsdp serve`` runs :func:`app.ui.server.main`.

Layout: :mod:`~app.ui.server` (``Dashboard``: one per server, ``main``; the
composition root that registers the tabs) and one subpackage per tab —
:mod:`~app.ui.recordings`, :mod:`~app.ui.live`, :mod:`~app.ui.train` (Train and
Tuning), :mod:`~app.ui.compare`, :mod:`~app.ui.ranking`, :mod:`~app.ui.export`,
:mod:`~app.ui.execute`, :mod:`~app.ui.generalise`, :mod:`~app.ui.improve` — over :mod:`~app.ui.common`:
:mod:`~app.ui.common.context` (``AppContext``: what every tab shares — store,
jobs, robot, notifications, store poller, panel registry),
:mod:`~app.ui.common.view` (``ClientView``: one per browser tab — selection,
playback, ghost, its GUI and scene), :mod:`~app.ui.common.scene` (``World``
shared, ``RobotScene`` per view), :mod:`~app.ui.common.playback` (player
thread), :mod:`~app.ui.common.clips` (what a view plays),
:mod:`~app.ui.common.plots` (per-joint uPlots), and small text and widget helpers.
Panels receive a view, never import the server module nor another tab.
Importing the package imports none of them (viser is loaded only when the
dashboard is).
"""

from __future__ import annotations

from typing import Any

__all__ = ["Dashboard", "main"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from app.ui import server

        return getattr(server, name)
    raise AttributeError(f"module 'app.ui' has no attribute {name!r}")
