"""Text for the dashboard's markdown and HTML: escaping, numbers, λ's."""

from __future__ import annotations

import html
import math
from typing import Any

__all__ = ["escape_md", "format_lambda"]


def escape_md(text: str) -> str:
    """Text safe to put into viser markdown (no HTML, no markdown syntax).

    Markdown punctuation is backslash-escaped first, then ``& < >`` become
    HTML entities (which viser's markdown decodes). Quotes need no escaping
    in markdown text, and their numeric entities (``&#x27;``) would be broken
    by escaping their ``#``.
    """
    out = str(text)
    for ch in "\\`*_[]()#|~!{}":
        out = out.replace(ch, "\\" + ch)
    return html.escape(out, quote=False)


def format_lambda(value: float) -> str:
    """λ for display: ``3.16``, ``1e-06``, ``0.001``."""
    if value == 0 or not math.isfinite(value):
        return f"{value:g}"
    if 1e-3 <= abs(value) < 1e4:
        return f"{value:.3g}"
    return f"{value:.2g}"


def _esc(x: Any) -> str:
    return html.escape(str(x), quote=True)


def _num(x: Any, fmt: str = ".3g") -> str:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "–"
    if not math.isfinite(v):
        return "–"
    return format(v, fmt)
