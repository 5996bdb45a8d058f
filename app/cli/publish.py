"""``lsdp publish``: write a static review page of runs (3D playback, Table 1, plots) to a folder."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from app.cli.common import UserError, positive_float
from app.cli.export import add_robot_options, add_scene_option, robot_from_args, scene_from_file


def register(sub: Any) -> argparse.ArgumentParser:
    """Add the ``publish`` sub-command to ``sub`` (argparse's sub-parsers)."""
    p = sub.add_parser(
        "publish",
        help="write a static review page of runs (3D playback, Table 1, joint plots) that any web server can host",
        description="Write a folder entered at DIR/index.html: for every run (a run id of the session "
                    "store, or a model file) a 3D playback of the demonstration and its primitive with "
                    "the racket paths (a viser scene recording played by viser's own client), the "
                    "run's Table-1 numbers, the limit and collision check, joint plots and the ranking "
                    "path as images, and the model file and C++ header to download. Without RUN_ID or "
                    "MODEL the store's finished runs are published. The folder needs no lsdp-studio "
                    "server: `python -m http.server -d DIR` or any static host shows it.",
        epilog="Examples: lsdp publish 3 7 -o review/; lsdp publish serve14.json coupled.json -o review/",
    )
    p.add_argument("items", nargs="*", metavar="RUN_ID|MODEL",
                   help="run ids of the store and/or model files (default: every finished run)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the folder to write")
    p.add_argument("--store", metavar="PATH", help="the session store (default: the dashboard's)")
    add_robot_options(p, "show and check against")
    add_scene_option(p)
    p.add_argument("--title", metavar="TEXT", help="page title (default 'lsdp-studio review')")
    p.add_argument("--fps", type=positive_float, default=30.0, metavar="F",
                   help="frames per second of the 3D recordings (default 30)")
    p.add_argument("--force", action="store_true",
                   help="write into a non-empty folder that lsdp publish did not write")
    return p


def run(args: argparse.Namespace) -> int:
    """``lsdp publish``."""
    from app.export.publish import PublishError, publish, run_from_model

    run_ids, models = [], []
    for item in args.items:
        if item.isdigit():
            run_ids.append(int(item))
        else:
            models.append(item)
    robot = robot_from_args(args, "publish", load_meshes=True)
    scene = scene_from_file(args.scene, robot)
    try:
        runs = [run_from_model(m) for m in models]
        if run_ids or not models:
            runs = _store_runs(args.store, run_ids or None) + runs
        index = publish(runs, Path(args.output), robot, scene=scene, title=args.title, fps=args.fps,
                        overwrite=args.force, progress=lambda line: print(f"  {line}", flush=True))
    except PublishError as err:
        raise UserError(str(err)) from None
    except ValueError as err:  # a joint count that does not match the robot, a bad primitive
        raise UserError(str(err)) from None
    print(f"wrote {index} ({len(runs)} run(s)); serve it with: python -m http.server -d {index.parent}")
    return 0


def _store_runs(path: str | None, run_ids: list[int] | None) -> list[Any]:
    from app.export.publish import runs_from_store
    from app.store import Store, StoreError, default_store_path

    store_path = Path(path) if path else default_store_path()
    if not store_path.is_file():
        raise UserError(f"--store {store_path}: no such store file")
    try:
        store = Store(store_path, read_only=True)
    except StoreError as err:
        raise UserError(str(err)) from None
    try:
        return runs_from_store(store, run_ids)
    finally:
        store.close()
