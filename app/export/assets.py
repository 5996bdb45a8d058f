"""The app's own static web assets (the top-level ``static/`` folder): logo, icons, the publish page.

``static/`` holds what the project draws itself: ``logo.svg`` / ``logo-dark.svg``
(the dashboard's brand in viser's title bar and the publish page's header),
``icons/`` (favicon, small UI icons) and ``publish/`` (the template and style
of ``lsdp publish``). This module finds the folder (the repository's, or
``$LSDP_STATIC_DIR``), reads assets by name and gives the title-bar
configuration the dashboard passes to ``server.gui.configure_theme``.
"""

from __future__ import annotations

import base64
import os
from pathlib import Path
from typing import Any

__all__ = ["STATIC_DIR", "asset_path", "read_asset", "data_uri", "titlebar_config"]

#: The folder of the app's static assets (override with ``LSDP_STATIC_DIR``): ``app/static``, a link to
#: the repository's top-level ``static/`` that the wheel packages as package data (pyproject.toml).
STATIC_DIR = Path(os.environ.get("LSDP_STATIC_DIR", Path(__file__).resolve().parents[1] / "static"))

_MIME = {".svg": "image/svg+xml", ".png": "image/png", ".css": "text/css", ".html": "text/html"}


def asset_path(name: str) -> Path:
    """Path of a static asset, e.g. ``"logo.svg"`` or ``"publish/style.css"``.

    Raises
    ------
    FileNotFoundError
        Naming the folder searched, when the asset is not there (or the name
        leaves the folder).
    """
    root = STATIC_DIR.resolve()
    path = (root / name).resolve()
    if root not in path.parents or not path.is_file():
        raise FileNotFoundError(f"static asset {name!r} not found in {root}")
    return path


def read_asset(name: str) -> bytes:
    """The bytes of a static asset (see :func:`asset_path`)."""
    return asset_path(name).read_bytes()


def data_uri(name: str) -> str:
    """A ``data:`` URI of an asset (images shown without a route of their own)."""
    path = asset_path(name)
    mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def titlebar_config(href: str | None = None) -> dict[str, Any]:
    """viser's ``TitlebarConfig`` with the lsdp-studio logo (light and dark), as data URIs.

    Use: ``server.gui.configure_theme(titlebar_content=titlebar_config(), ...)``.
    """
    return {
        "buttons": None,
        "image": {
            "image_url_light": data_uri("logo.svg"),
            "image_url_dark": data_uri("logo-dark.svg"),
            "image_alt": "lsdp-studio",
            "href": href,
        },
    }
