"""``lsdp serve``: the dashboard; its options are the dashboard's own (``app.ui.server``)."""

from __future__ import annotations

import argparse
from typing import Any

from app.cli.common import PROG, err


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``serve`` sub-command to ``sub`` (only for ``lsdp --help``: ``main`` hands its arguments on)."""
    return sub.add_parser(
        "serve",
        help="start the dashboard (all options are the dashboard's: lsdp serve --help)",
        description="Start the teach-in dashboard (viser). Options such as --host, --port, "
                    "--store and --urdf are passed to app.ui.server.",
        add_help=False,
    )


def run_argv(argv: list[str]) -> int:
    """Hand the remaining arguments to the dashboard (``app.ui.server.main``)."""
    try:
        from app.ui import server
    except ModuleNotFoundError as exc:
        if exc.name not in ("app.ui.server", "app.ui"):
            raise
        if any(a in ("-h", "--help") for a in argv):
            print(f"usage: {PROG} serve [--host HOST] [--port PORT] [--store PATH] [--urdf PATH] ...\n\n"
                  "Start the teach-in dashboard (not installed in this build yet).")
            return 0
        err("the dashboard (app.ui.server) is not available in this build yet")
        return 1
    rc = server.main(argv)
    return int(rc or 0)
