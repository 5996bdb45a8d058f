"""``lsdp doctor``: check a session store's health and repair what can be repaired without losing data."""

from __future__ import annotations

import argparse
from typing import Any

from app.cli.common import UserError


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``doctor`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "doctor",
        help="check a session store (integrity, orphaned rows, runs left running) and repair it",
        description="Check a session store file: SQLite's integrity check, orphaned rows, runs left "
                    "running by a server that is gone, done runs without a primitive, primitives that no "
                    "longer load. Repairs what can be repaired without losing data (interrupted runs -> "
                    "failed, orphaned primitives kept but detached, orphaned demonstrations removed, "
                    "indexes rebuilt), after a backup copy <store>.backup-<time>; copies the readable "
                    "rows of a damaged store into <store>.salvaged-<time>.sqlite, leaving the original. "
                    "Never repairs while a server holds the store. Exit 0 when healthy, 1 when problems remain.",
        epilog="Example: lsdp doctor --store ~/.local/share/lsdp-studio/session.sqlite",
    )
    p.add_argument("--store", metavar="PATH", help="the store file (default: the dashboard's default store)")
    p.add_argument("--check-only", action="store_true", help="report only, change nothing")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp doctor``: print the report; exit 1 when problems remain."""
    from app.store import default_store_path
    from app.store.doctor import examine

    path = args.store if args.store is not None else default_store_path()
    report = examine(path, repair=not args.check_only)
    print("\n".join(report.lines()))
    if not report.healthy:
        worst = next(f for f in report.findings if not f.repaired and f.severity != "info")
        raise UserError(f"{report.path}: {worst.message}")
    return 0
