"""The Generalise tab (issue 23): a policy over task conditions, queried live.

:func:`register` gives every view of a dashboard the tab; the panel is
:class:`~app.ui.generalise.panel.GeneralisePanel`, its widget-free state
:mod:`app.ui.generalise.state`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["attach", "register"]


def attach(view: Any) -> Any:
    """Panel factory: the Generalise tab of ``view``."""
    from app.ui.generalise.panel import GeneralisePanel

    return GeneralisePanel(view)


def register(dashboard: Any) -> None:
    """Give every tab of ``dashboard`` a Generalise tab (after Tuning)."""
    dashboard.register_panel("generalise", "Generalise", attach, icon="ARROWS_SPLIT", order=48)
