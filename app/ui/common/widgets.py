"""Small helpers the tabs' widgets share: which button of a group was clicked, download formats, colours."""

from __future__ import annotations

from typing import Any

__all__ = ["FORMATS"]


#: Download button label → file format.
FORMATS = {"Download CSV": "csv", "SVG": "svg", "PNG": "png"}


def _clicked(event: Any, group: Any) -> str:
    """The label of the button clicked in a button group."""
    return str(getattr(getattr(event, "target", None), "value", None) or group.value)


def _hex(color: str) -> str | None:
    """``rgb(r,g,b)`` → ``#rrggbb`` (matplotlib colours); other strings as they are."""
    c = color.strip()
    if c.startswith("rgb(") and c.endswith(")"):
        try:
            r, g, b = (int(float(x)) for x in c[4:-1].split(",")[:3])
            return f"#{r:02x}{g:02x}{b:02x}"
        except ValueError:
            return None
    return c or None
