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


# --------------------------------------------------------------- third-party arms (example-robot-data)
def _erd_robots() -> Path:
    try:
        import example_robot_data  # noqa: F401  (BSD; installed in the venv for these benchmarks only)
    except ImportError:
        pass
    import sys

    root = Path(sys.prefix) / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / \
        "site-packages" / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
    if not root.is_dir():
        import pytest

        pytest.skip(f"example-robot-data not installed ({root} not found)")
    return root


def _min_jerk(q0: np.ndarray, q1: np.ndarray, duration: float):
    def q_at(t: np.ndarray) -> np.ndarray:
        s = np.clip(np.asarray(t) / duration, 0.0, 1.0)[:, None]
        return q0 + (q1 - q0) * (10 * s**3 - 15 * s**4 + 6 * s**5)

    return q_at


def _old_exclusion(robot, scene):
    """What the check did before: every pair touching in the (guessed) home posture left out, unreported."""
    from dataclasses import replace

    from app.export.acm import _contacts
    from app.export.bodies import robot_bodies

    model = robot_bodies(robot)
    home = _contacts(model, model.transforms(robot, robot.home[None]))[0]
    pairs = sorted(tuple(sorted(k)) for k in home if k not in model.adjacent)
    return pairs, replace(scene, allowed_pairs=tuple(pairs))


def _pair_clearance(robot, q_at, pair, duration: float, n: int = 401) -> tuple[float, float]:
    """Smallest distance (m) of one body pair over the movement, on n samples, and when."""
    from trimesh.collision import CollisionManager

    from app.export.bodies import robot_bodies

    model = robot_bodies(robot)
    idx = [next(i for i, b in enumerate(model.bodies) if b.name == name) for name in pair]
    t = np.linspace(0.0, duration, n)
    tf = model.transforms(robot, q_at(t))
    managers = []
    for i in idx:
        m = CollisionManager()
        for j, (_, mesh) in enumerate(model.bodies[i].pieces):
            m.add_object(str(j), mesh)
        managers.append(m)
    best = (np.inf, np.nan)
    for k in range(n):
        for m, i in zip(managers, idx, strict=True):
            for j in range(len(model.bodies[i].pieces)):
                m.set_transform(str(j), tf[i, k])
        d = float(managers[0].min_distance_other(managers[1]))
        best = min(best, (d, float(t[k])))
    return best


def test_third_party_arms(tmp_path: Path) -> None:
    """Panda (fingers), UR5, Kinova j2s6s200 by --urdf: pairs touching at the guessed home are checked now."""
    import pytest

    from app.export.acm import collision_matrix
    from app.export.collision import check_trajectory
    from app.export.obstacles import default_scene
    from app.robots import load_robot
    from app.robots.add import AddOptions, add_robot

    root = _erd_robots()
    cases = {
        # (URDF, start posture, end posture): the Panda from its SRDF 'default' towards a stretched
        # elbow and wrist (link7 passes link5), the Kinova from 'arm_up' folding towards its limits
        "panda": (root / "panda_description/urdf/panda.urdf",
                  [0, -0.785398, 0, -2.35619, 0, 1.5707, 0.785398, 0.001],
                  [0, 0.2, 0, -0.25, 0, 0.45, 0.785398, 0.001]),
        "ur5": (root / "ur_description/urdf/ur5_robot.urdf", [0, -1.57, 1.57, -1.57, -1.57, 0],
                [1.0, -1.2, 2.6, -2.9, 1.0, 0.5]),
        "kinova": (root / "kinova_description/robots/kinova.urdf", [1.5707, 2.618, -1.5707, 3.1415, 2.618, 0.0],
                   None),  # folds into the guessed home (zeros clipped into the limits)
    }
    for name, (urdf, q0, q1) in cases.items():
        if not urdf.is_file():
            pytest.skip(f"{urdf} not found")
        robot = load_robot(urdf, load_meshes=False)
        q1 = robot.home if q1 is None else q1
        scene = default_scene(robot)
        q_at = _min_jerk(np.asarray(q0, float), np.asarray(q1, float), 2.0)
        new = check_trajectory(q_at, 0.0, 2.0, robot, scene)
        old_pairs, old_scene = _old_exclusion(robot, scene)
        old = check_trajectory(q_at, 0.0, 2.0, robot, old_scene)
        new_self = sorted({tuple(sorted(c.bodies)) for c in new.contacts if c.bodies[1] in robot.urdf.link_map})
        old_self = sorted({tuple(sorted(c.bodies)) for c in old.contacts if c.bodies[1] in robot.urdf.link_map})
        print(f"\n[bench_robots] {name} (--urdf, guessed home {np.round(robot.home, 2).tolist()}): pairs touching "
              f"there {old_pairs}; before (left out, unreported): {old.clearance_text()}, self-contacts "
              f"{old_self}; now (checked): {new.clearance_text()}, self-contacts {new_self}; left out now: "
              f"{[str(p) for p in new.skipped_pairs if p.reason != 'adjacent']} + "
              f"{sum(p.reason == 'adjacent' for p in new.skipped_pairs)} adjacent; {new.seconds:.2f} s")
        for pair in old_pairs:
            d, when = _pair_clearance(robot, q_at, pair, 2.0)
            print(f"[bench_robots] {name} {pair[0]} - {pair[1]} (left out before): closest {d * 1000:.1f} mm "
                  f"at t = {when:.3f} s")
        assert not any(p.reason == "default" for p in new.skipped_pairs)  # a guessed home disables nothing
        t0 = time.perf_counter()
        add = add_robot(AddOptions(urdf=urdf, name=name, to=tmp_path, home=q0, samples=1000),
                        collision_matrix=lambda r, n, h: (collision_matrix(r, samples=n, home_given=h).to_json(), []))
        reasons = {}
        for p in add.meta["collision_matrix"]:
            reasons.setdefault(p["reason"], []).append(f"{p['a']}-{p['b']}")
        print(f"[bench_robots] lsdp robot add {name} --home <its SRDF posture> --samples 1000: "
              f"{len(add.copied)} mesh files, {time.perf_counter() - t0:.1f} s; matrix "
              f"{ {k: (len(v) if k == 'adjacent' else v) for k, v in reasons.items()} }")
