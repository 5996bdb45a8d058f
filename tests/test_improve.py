"""Policy search: parameter subsets from the ranking, CMA-ES / PI^BB, the improved model file, the CLI."""

from __future__ import annotations

import csv
import hashlib
import json
import re

import numpy as np
import pytest

from app.core import Primitive
from app.improve import (ImproveOptions, ParameterSubset, SearchOptions, improve_primitive, parse_params,
                         run_search, select_features)
from app.robots import get_robot
from improve_helpers import wam_primitive


@pytest.fixture(scope="module")
def robot():
    return get_robot("wam7", load_meshes=False)


def test_parse_params_and_k_larger_than_the_model():
    assert parse_params("top:3") == ("top", 3)
    assert parse_params("all") == ("all", None)
    for bad in ("top", "top:x", "first:3", "top:0"):
        with pytest.raises(ValueError, match="--params"):
            parse_params(bad)
    with pytest.raises(ValueError, match="larger than the model's 8 features"):
        select_features(wam_primitive(k=8), "top:9")


def test_subsets_follow_the_ranking_and_the_seed():
    p = wam_primitive(k=8)
    order = p.ranking["order"]
    assert select_features(p, "top:3", "entry") == order[:3]
    assert select_features(p, "bottom:2", "entry") == order[-2:]
    assert select_features(p, "top:3", "contribution") == p.ranking["contribution_order"][:3]
    assert select_features(p, "random:4", seed=5) == select_features(p, "random:4", seed=5)
    assert sorted(select_features(p, "all")) == list(range(8))


@pytest.mark.parametrize("coupling", ["joint", "demo"])
@pytest.mark.parametrize("with_basis", [False, True])
def test_nothing_outside_the_subset_changes(coupling, with_basis):
    p = wam_primitive(k=6, coupling=coupling, seed=3)
    t = np.linspace(p.t_start, p.t_end, 120)
    feats = [4, 1]
    sub = ParameterSubset(p, feats, t, demo=1 if coupling == "demo" else 0, with_basis=with_basis)
    z = np.random.default_rng(0).standard_normal(sub.size)
    new = sub.primitive_of(z)
    others = [i for i in range(6) if i not in feats]
    np.testing.assert_array_equal(new.theta[others], p.theta[others])
    np.testing.assert_array_equal(new.centers[:, others], p.centers[:, others])
    np.testing.assert_array_equal(new.widths[:, others], p.widths[:, others])
    if coupling == "demo":
        np.testing.assert_array_equal(new.theta[:, 0], p.theta[:, 0])      # the other demonstration
    if not with_basis:
        np.testing.assert_array_equal(new.centers, p.centers)
        np.testing.assert_array_equal(new.widths, p.widths)
    assert not np.array_equal(new.theta[feats], p.theta[feats])
    np.testing.assert_array_equal(new.intercepts, p.intercepts)
    # the batched trajectories are the new primitive's
    q, qd, qdd = sub.trajectories(np.stack([np.zeros(sub.size), z]))
    demo = sub.demo
    np.testing.assert_allclose(q[0], p.evaluate(t, demo=demo), atol=1e-12)
    for d, arr in enumerate((q, qd, qdd)):
        np.testing.assert_allclose(arr[1], new.evaluate(t, derivative=d, demo=demo), atol=1e-9 * (1 + 100 * d))


def _quadratic(Z):
    c = ((Z - 0.7) ** 2).sum(axis=1)
    c[Z[:, 0] > 3] = np.nan            # a failed region: never chosen
    return c, c < 1e-2


@pytest.mark.parametrize("method", ["cma", "pibb"])
def test_search_is_seeded_monotone_and_never_picks_nan(method):
    opts = SearchOptions(method=method, rollouts=120, seed=4, sigma=1.0)
    a = run_search(_quadratic, 3, opts, parent_cost=float(_quadratic(np.zeros((1, 3)))[0][0]))
    b = run_search(_quadratic, 3, opts, parent_cost=float(_quadratic(np.zeros((1, 3)))[0][0]))
    np.testing.assert_array_equal(a.costs, b.costs)
    assert a.n_rollouts == 120
    assert np.all(np.diff(a.best_curve) <= 0)
    assert np.isfinite(a.best_cost) and a.best_cost < 0.1 * 3 * 0.49
    assert a.best_cost == pytest.approx(float(_quadratic(a.best_z[None])[0][0]))
    assert a.first_solved is None or np.isfinite(a.costs[a.first_solved - 1])
    c = run_search(_quadratic, 3, SearchOptions(method=method, rollouts=120, seed=5))
    assert not np.array_equal(a.costs, c.costs)


def test_cancel_stops_after_the_update():
    res = run_search(_quadratic, 2, SearchOptions(method="pibb", rollouts=500, popsize=10),
                     progress=lambda info: info["rollouts"] < 30)
    assert res.cancelled and res.n_rollouts == 30


def _viapoint(p, robot, offset=(0.0, 0.03, 0.0), time=0.5):
    path = robot.fk_path(p.evaluate(np.array([time])), "racket")[0]
    return {"kind": "viapoint", "time": time, "point": (path + np.asarray(offset)).tolist(), "tolerance": 0.01}


def test_improve_reaches_a_viapoint_and_keeps_provenance(robot):
    p = wam_primitive(k=8, seed=1)
    task = _viapoint(p, robot)
    res = improve_primitive(p, task, robot, ImproveOptions(params="top:4", method="cma", rollouts=80, seed=2),
                            parent={"path": "parent.json"})
    assert res.best_row["cost"] < res.parent_row["cost"]
    lin = res.primitive.lineage                                         # the model file's own field
    assert lin["parent"]["path"] == "parent.json" and lin["seed"] == 2 and lin["method"] == "cma"
    assert lin["parent"]["cost"] == pytest.approx(res.parent_row["cost"])
    assert lin["subset"] == {"params": "top:4", "order": "entry", "features": p.ranking["order"][:4],
                             "with_basis": False}
    assert lin["task"]["kind"] == "viapoint" and lin["backend"] == "sequential"
    again = Primitive.from_json(res.primitive.to_json())               # an ordinary, valid model file
    assert again.lineage == lin and p.lineage is None
    assert again.metrics["improvement"]["best_cost"] == pytest.approx(res.best_row["cost"])
    same = improve_primitive(p, task, robot, ImproveOptions(params="top:4", method="cma", rollouts=80, seed=2))
    np.testing.assert_array_equal(same.primitive.theta, res.primitive.theta)


def test_cli_improve_and_task_check(tmp_path, robot):
    from app.cli import main

    p = wam_primitive(k=6, seed=2)
    model = tmp_path / "m.json"
    model.write_text(p.to_json())
    task = tmp_path / "via.json"
    task.write_text(json.dumps(_viapoint(p, robot, offset=(0.0, 0.0, 0.02))))
    out, log = tmp_path / "out.json", tmp_path / "curve.csv"
    assert main(["improve", str(model), "--task", str(task), "--params", "top:3", "--method", "pibb",
                 "--rollouts", "40", "--seed", "1", "-o", str(out), "--log", str(log), "--quiet"]) == 0
    rows = list(csv.DictReader(log.open()))
    assert [int(r["rollout"]) for r in rows] == list(range(1, 41))
    best = [float(r["best_cost"]) for r in rows]
    assert all(b2 <= b1 for b1, b2 in zip(best, best[1:]))
    improved = Primitive.from_json(out.read_text())
    assert improved.metrics["improvement"]["rollouts"] == 40
    lin = improved.lineage
    assert lin["parent"] == {"path": str(model), "sha256": hashlib.sha256(model.read_bytes()).hexdigest(),
                             "cost": pytest.approx(lin["parent"]["cost"])}
    assert (lin["method"], lin["seed"], lin["subset"]["params"], lin["task"]["point"]) == (
        "pibb", 1, "top:3", pytest.approx(json.loads(task.read_text())["point"]))
    bad = tmp_path / "never.json"
    assert main(["improve", str(model), "--task", str(task), "--params", "top:7", "-o", str(bad)]) == 1
    assert not bad.exists()
    serve = tmp_path / "serve.json"
    serve.write_text('{"kind": "serve"}')
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["task", "check", str(model), "--task", str(serve), "--json"]) == 0
    row = json.loads(buf.getvalue())
    assert {"cost", "hit", "landing"} <= set(row)


def test_sim_solver_tracks_close_to_the_command(robot):
    pytest.importorskip("app.execute.sim")
    from app.tasks import bind_task, load_task

    p = wam_primitive(k=6, seed=2)
    spec = load_task(_viapoint(p, robot, offset=(0.0, 0.0, 0.0)))
    kin = bind_task(spec, p, robot).parent_costs
    sim = bind_task(spec, p, robot, solver="sim").parent_costs
    assert kin.terms["distance"][0] < 1e-4                # linear interpolation between samples
    assert 0 < sim.terms["distance"][0] < 0.05          # the measured trajectory lags the command a little


@pytest.mark.parametrize("text, needle", [
    (None, "task file not found"),
    ("{not json", "not valid JSON (line 1"),
    ('{"kind": "viapoint", "time": 0.5, "point": [0, 0, 0], "tolerance": -1}', "'tolerance' must be > 0"),
])
def test_cli_bad_task_file_is_one_line_and_writes_nothing(tmp_path, capsys, text, needle):
    from app.cli import main

    model = tmp_path / "m.json"
    model.write_text(wam_primitive(k=4).to_json())
    task = tmp_path / "t.json"
    if text is not None:
        task.write_text(text)
    out = tmp_path / "out.json"
    assert main(["improve", str(model), "--task", str(task), "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert needle in err and str(task) in err and "Traceback" not in err
    assert not out.exists()


def test_rollouts_on_a_dask_cluster_give_the_same_search(robot):
    """The sweeps' backend (app.parallel): a real in-process LocalCluster (loky processes: bench_improve)."""
    distributed = pytest.importorskip("distributed")
    p = wam_primitive(k=6, seed=4)
    task = _viapoint(p, robot)
    opts = dict(params="top:3", method="pibb", rollouts=30, seed=3)
    one = improve_primitive(p, task, robot, ImproveOptions(**opts))
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        on = improve_primitive(p, task, robot, ImproveOptions(**opts, dask=cluster.scheduler_address),
                               problem=one.problem)
    assert on.backend == f"dask ({cluster.scheduler_address}, 1 workers)" == on.primitive.lineage["backend"]
    np.testing.assert_array_equal(one.search.costs, on.search.costs)
    np.testing.assert_array_equal(one.primitive.theta, on.primitive.theta)


def test_cli_improve_refuses_an_unreachable_dask_scheduler(tmp_path, capsys, robot):
    from app.cli import main

    p = wam_primitive(k=6, seed=2)
    model, task, out = tmp_path / "m.json", tmp_path / "via.json", tmp_path / "out.json"
    model.write_text(p.to_json())
    task.write_text(json.dumps(_viapoint(p, robot)))
    assert main(["improve", str(model), "--task", str(task), "--dask", "tcp://127.0.0.1:9", "--dask-timeout",
                 "0.5", "-o", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9" in err and "Traceback" not in err
    assert not out.exists()


def _lineage(**change):
    lin = {"parent": {"path": "parent.json", "sha256": "ab" * 32, "cost": 0.03},
           "task": {"kind": "viapoint", "time": 0.5, "point": [0.1, 0.2, 0.3], "tolerance": 0.01},
           "subset": {"params": "top:2", "order": "entry", "features": [3, 1], "with_basis": False},
           "method": "cma", "seed": 4}
    for key, value in change.items():
        where, _, sub = key.partition("__")
        if sub:
            lin[where] = {**lin[where], sub: value}
        elif value is None:
            lin.pop(where)
        else:
            lin[where] = value
    return lin


def test_lineage_round_trips_and_older_files_load_unchanged():
    p = wam_primitive(k=6, seed=1)
    text = p.to_json()
    assert "lineage" not in json.loads(text) and Primitive.from_json(text).lineage is None   # older files
    from dataclasses import replace

    q = replace(p, lineage=_lineage(rollouts=40, solver="kinematic", accepted={"run_id": 3, "time": 1.7e9}))
    again = Primitive.from_json(q.to_json())
    assert again.lineage == q.lineage and again.lineage["subset"]["features"] == [3, 1]


@pytest.mark.parametrize("change, field", [
    ({"seed": None}, "lineage.seed"),
    ({"seed": -1}, "lineage.seed"),
    ({"colour": "red"}, "lineage"),
    ({"parent": {"cost": 1.0}}, "lineage.parent"),
    ({"parent__sha256": "xyz"}, "lineage.parent.sha256"),
    ({"parent__run_id": True}, "lineage.parent.run_id"),
    ({"subset__features": [3, 6]}, "lineage.subset.features[1]"),
    ({"subset__features": [1, 1]}, "lineage.subset.features"),
    ({"subset__order": "random"}, "lineage.subset.order"),
    ({"subset__with_basis": None}, "lineage.subset.with_basis"),
    ({"task": {"point": [0, 0, 0]}}, "lineage.task"),
    ({"task": {"kind": "viapoint", "pad": "x" * 70_000}}, "lineage.task"),
    ({"method": ""}, "lineage.method"),
    ({"accepted": {"time": -5}}, "lineage.accepted.time"),
])
def test_a_bad_lineage_is_refused_on_load_naming_the_field(change, field):
    data = json.loads(wam_primitive(k=6, seed=1).to_json())
    data["lineage"] = _lineage(**change)
    with pytest.raises(ValueError, match=re.escape(f"field '{field}'")):
        Primitive.from_json(json.dumps(data))
    data["lineage"] = [1, 2]
    with pytest.raises(ValueError, match="field 'lineage': expected an object or null"):
        Primitive.from_json(json.dumps(data))
