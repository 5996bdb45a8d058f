"""The Improve tab: policy search on the shown primitive's top-ranked parameters against a task.

:func:`register` adds the tab to every view of a dashboard. The tab builds
the task (a via-point placed with viser's transform controls in 3D, or the
serve), the subset (K from the ranking, shown on the ranked list), the
budget, runs the ``improve`` job in the worker (:mod:`app.jobs.improve`),
draws the live learning curve per rollout (cost and best cost), plays the
best rollout so far as the ghost while the search runs (at most every
:data:`~app.ui.improve.panel.GHOST_INTERVAL_S`), shows the result as the ghost
(for the serve with its ball flight and landing) and **Accept** keeps the new
primitive version with its ``lineage`` (parent, task, subset, method, seed;
the accepting run and time).
"""

from __future__ import annotations

from typing import Any

__all__ = ["register", "attach"]


def attach(view: Any) -> Any:
    """Factory of ``register_panel("improve", "Improve", attach)``."""
    from app.ui.improve.panel import ImprovePanel

    return ImprovePanel(view)


def register(dashboard: Any) -> None:
    """Give every tab of ``dashboard`` an Improve tab (after Tuning, before Export)."""
    dashboard.register_panel("improve", "Improve", attach, icon="ROCKET", order=47)
