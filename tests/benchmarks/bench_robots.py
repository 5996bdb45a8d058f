"""Figures for the robot model: racket path of a 500-sample trajectory, FK error vs the vectors.

Run: ``.venv/bin/python -m pytest -q -s tests/benchmarks/bench_robots.py`` (or ``make bench``).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from app.robots import get_robot

POINT_LINKS = {"shoulder": "link1", "elbow": "link4", "wrist": "link7", "tool_plate": "tool_plate",
               "eff": "eff", "ball_holder": "holder"}


def _best_of(fn, repeats: int = 50) -> float:
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def test_racket_path_time(serves: list) -> None:
    robot = get_robot("wam7", mount="lab", load_meshes=False)
    _, q = serves[0]
    q = q[:500]
    assert q.shape == (500, 7)
    batched = _best_of(lambda: robot.fk_path(q))

    def per_sample() -> None:
        for row in q:
            robot.urdf.update_cfg(robot.urdf_cfg(row))
            robot.urdf.get_transform("racket")

    loop = _best_of(per_sample, repeats=3)
    print(f"\n[bench_robots] racket path, 500 samples (robot_14), vectorised fk_path: {batched * 1e3:.2f} ms "
          f"(best of 50); per-sample yourdfpy update_cfg+get_transform: {loop * 1e3:.0f} ms")


def test_fk_error_vs_vectors(facts_dir: Path) -> None:
    vectors = json.loads((facts_dir / "wam-fk-test-vectors.json").read_text())
    q = np.array([c["q"] for c in vectors["configs"]])
    for mount, key in (("lab", "sl_world"), ("upright", "barrett_mount")):
        robot = get_robot("wam7", mount=mount, load_meshes=False)
        err_p = 0.0
        for point, link in POINT_LINKS.items():
            rows = [i for i, c in enumerate(vectors["configs"]) if point in c[key]]
            if rows:
                ref = np.array([vectors["configs"][i][key][point] for i in rows])
                err_p = max(err_p, float(np.abs(robot.fk_path(q[rows], link) - ref).max()))
        msg = f"\n[bench_robots] {mount}: max |position error| over {len(q)} configs x points = {err_p:.2e} m"
        if key == "sl_world":
            rot = robot.fk_transforms(q, "eff")[:, :3, :3]
            err_r = float(np.abs(rot - np.array([c[key]["eff_R_rows"] for c in vectors["configs"]])).max())
            msg += f", max |R_eff entry error| = {err_r:.2e}"
        print(msg)
