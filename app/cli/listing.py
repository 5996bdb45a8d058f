"""``lsdp list``: the store's recordings and their demonstrations, for people and scripts.

(The module is ``listing``: a submodule ``app.cli.list`` would shadow the builtin ``list`` inside ``app.cli``.)
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from app.cli.common import UserError


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``list`` sub-command to ``sub``."""
    p = sub.add_parser(
        "list",
        help="list the store's recordings and demonstrations",
        description="Print the recordings of a session store with their demonstrations. Reads the "
                    "store read-only, so it works while `lsdp serve` uses it. With --json: a list of "
                    '{"id", "name", "n_samples", "rate_hz", "duration_s", "demonstrations": '
                    '[{"id", "start", "stop"}]} with start/stop in seconds from the recording\'s start.',
        epilog="Example: lsdp list --json | jq '.[].name'",
    )
    p.add_argument("--store", metavar="PATH", help="the store file (default: the user's session store)")
    p.add_argument("--json", action="store_true", help="print JSON for scripts")
    return p


def listing(store: Any) -> list[dict[str, Any]]:
    """The ``--json`` document of an open store."""
    demos_by_rec: dict[int, list[Any]] = {}
    for d in store.list_demonstrations():
        demos_by_rec.setdefault(d.recording_id, []).append(d)
    out = []
    for r in store.list_recordings():
        rate = float(r.sample_rate)
        out.append({
            "id": r.id,
            "name": r.name,
            "n_samples": r.n_samples,
            "rate_hz": rate,
            "duration_s": r.n_samples / rate if rate > 0 else None,
            "demonstrations": [{"id": d.id, "start": d.start / rate, "stop": d.stop / rate}
                               for d in demos_by_rec.get(r.id, [])],
        })
    return out


def run(args: argparse.Namespace) -> int:
    """``lsdp list``."""
    from app.store import Store, StoreError, default_store_path

    path = Path(args.store) if args.store else default_store_path()
    if not path.exists():
        raise UserError(f"{path}: no such store file")
    try:
        with Store(path, read_only=True) as store:
            rows = listing(store)
    except StoreError as exc:
        raise UserError(str(exc)) from None
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    if not rows:
        print(f"{path}: no recordings")
    for r in rows:
        dur = f"{r['duration_s']:.2f} s" if r["duration_s"] is not None else "?"
        print(f"{r['id']:>4}  {r['name']}  {r['n_samples']} samples  {r['rate_hz']:g} Hz  {dur}  "
              f"{len(r['demonstrations'])} demonstration(s)")
        for d in r["demonstrations"]:
            print(f"        #{d['id']:<4} {d['start']:.3f}-{d['stop']:.3f} s")
    return 0
