"""``lsdp doctor``: check a session store's health and repair what can be repaired without losing data."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError, err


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
                    "Never repairs while a server holds the store. Exit 0 when healthy, and when there is no "
                    "store yet at the default path (a fresh install: `lsdp serve` creates it); 1 when problems "
                    "remain or the --store file given does not exist.",
        epilog="Example: lsdp doctor --store ~/.local/share/lsdp-studio/session.sqlite",
    )
    p.add_argument("--store", metavar="PATH", help="the store file (default: the dashboard's default store)")
    p.add_argument("--check-only", action="store_true", help="report only, change nothing")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp doctor``: print the report; exit 1 when problems remain (said once, in the report)."""
    from app.store import default_store_path
    from app.store.doctor import examine

    if args.store is None and not (path := default_store_path()).exists():
        print(f"{path}: no store yet (nothing recorded or trained on this machine); `lsdp serve` creates it "
              "on its first start. Nothing to check.")
        return 0
    path = Path(args.store).expanduser() if args.store is not None else default_store_path()
    if not path.exists():
        raise UserError(f"{path}: no such store file (a store is created by `lsdp serve --store {path}`)")
    report = examine(path, repair=not args.check_only)
    print("\n".join(report.lines()))
    if not report.healthy:
        left = [f for f in report.findings if not f.repaired and f.severity != "info"]
        more = f" (and {len(left) - 1} more problem(s), listed above)" if len(left) > 1 else ""
        err(f"{report.path}: {left[0].message}{more}")
        return 1
    return 0
