"""λ sweeps in parallel: real joblib processes, a real dask.distributed LocalCluster, the CLI
end to end, and the ``sweep`` job in a real JobManager worker."""

from __future__ import annotations

import inspect
import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from app.core.evaluate import crossval
from app.core.lsdp import LSDP
from app.data.formats import write_npz
from app.data.recording import Demonstration, Recording
from app.jobs import JobManager
from app.jobs.sweep import SweepError, read_csv, run_sweep, submit_sweep, write_csv
from app.store import Store

REPO = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(REPO), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
RAW = {"penalty": "raw"} if "penalty" in inspect.signature(LSDP.__init__).parameters else {}
FAST = {"max_iter": 2, **RAW}


def _demos(d: int = 3, n: int = 80, joints: int = 2, noise: float = 0.01) -> list[tuple[np.ndarray, np.ndarray]]:
    """Small movements of another kind than the serves: 0.8 s, mixed sines, a mirrored joint, some noise
    (so that the trade-off curve has a knee)."""
    t = np.linspace(0.0, 0.8, n)
    rng = np.random.default_rng(7)
    out = []
    for j in range(d):
        q1 = np.sin(2 * np.pi * t / 0.8 + 0.3 * j) + 0.2 * j * t
        cols = [q1, -q1][:joints] if joints <= 2 else [q1, -q1, *(np.cos((i + 1) * t) for i in range(joints - 2))]
        q = np.stack(cols, axis=1)
        out.append((t, q + noise * rng.standard_normal(q.shape)))
    return out


def _key(rows: list[dict]) -> list[tuple]:
    return [(r["task"], r["kind"], r["demo"], r["n_features"], round(r["residual_norm"], 9)) for r in rows]


# --------------------------------------------------------------------------- joblib and dask


@pytest.fixture(scope="module")
def plan_and_serial() -> tuple[list, list, list]:
    demos = _demos(2, n=60)
    tasks = crossval.plan("lsdp", 2, [0.01, 1.0], [1e-6], cv="demos", options=FAST, frontier=False)
    serial = run_sweep(demos, tasks, n_jobs=1)
    assert serial.backend == "sequential" and not serial.cancelled
    return demos, tasks, serial.rows


def test_loky_processes_give_the_rows_of_the_serial_run(plan_and_serial) -> None:
    demos, tasks, serial = plan_and_serial
    seen: list[tuple[int, int]] = []
    res = run_sweep(demos, tasks, n_jobs=2, on_row=lambda row, done, total: seen.append((done, total)))
    assert res.backend == "loky (2 processes)"
    assert seen == [(i + 1, len(tasks)) for i in range(len(tasks))]
    assert [r["task"] for r in res.rows] == list(range(len(tasks)))
    assert _key(res.rows) == _key(serial)
    assert all(r["status"] == "ok" and math.isfinite(r["cv_relative_residual"]) for r in res.rows)


def test_a_dask_local_cluster_runs_the_same_code(plan_and_serial) -> None:
    distributed = pytest.importorskip("distributed")
    demos, tasks, serial = plan_and_serial
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        res = run_sweep(demos, tasks, dask=cluster.scheduler_address)
        assert res.backend.startswith("dask (") and "2 workers" in res.backend
        assert _key(res.rows) == _key(serial)
        stopped = run_sweep(demos, tasks, dask=cluster.scheduler_address, should_stop=lambda: True)
        assert stopped.cancelled and 1 <= len(stopped.rows) < len(tasks)


def test_stop_abandons_the_rest() -> None:
    demos = _demos(1)
    tasks = crossval.plan("lsdp", 1, [0.01, 0.1, 1.0, 10.0], [1e-7, 1e-6], options=FAST, frontier=False)
    res = run_sweep(demos, tasks, n_jobs=2, should_stop=lambda: True)
    assert res.cancelled and 1 <= len(res.rows) < len(tasks)


def test_a_sweep_stopped_early_has_points_across_the_grid() -> None:
    """Tasks go out in a shuffled order: the first rows of a stopped sweep are not the grid's first row."""
    demos = _demos(1, n=40)
    l1, l2 = [0.01, 0.1, 1.0, 10.0], [1e-8, 1e-7, 1e-6, 1e-5]
    tasks = crossval.plan("lsdp", 1, l1, l2, options=FAST, frontier=False)
    seen: list[int] = []
    res = run_sweep(demos, tasks, n_jobs=1, on_row=lambda row, done, total: seen.append(row["task"]),
                    should_stop=lambda: len(seen) >= 6)
    assert res.cancelled and len(res.rows) == 6
    assert [r["task"] for r in res.rows] == sorted(seen) != list(range(6))
    assert len({r["lambda1"] for r in res.rows}) >= 3 and len({r["lambda2"] for r in res.rows}) >= 3


def test_a_choice_at_the_end_of_its_grid_says_so() -> None:
    from app.core.evaluate.selection import Choice
    from app.jobs.sweep import at_edge

    l1, l2 = [1e-3, 1e-2, 1e-1], [1e-8, 1e-6, 1e-4]
    top = Choice("knee", 0, {"lambda1": 1e-2, "lambda2": 1e-4}, "")
    assert at_edge(top, l1, l2) == ["λ2 at the top of its grid"]
    assert at_edge(Choice("cv", 0, {"lambda1": 1e-3, "lambda2": 1e-8}, ""), l1, l2) == [
        "λ1 at the bottom of its grid", "λ2 at the bottom of its grid"]
    assert at_edge(Choice("target", 0, {"lambda1": 1e-2, "lambda2": 1e-6}, ""), l1, l2) == []
    assert at_edge(top, l1, [1e-6, 1e-4]) == []  # two values: no inside to speak of


def test_an_unreachable_scheduler_is_a_clear_error() -> None:
    with pytest.raises(SweepError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        run_sweep(_demos(1), crossval.plan("lsdp", 1, [1.0], [1e-6]), dask="tcp://127.0.0.1:9",
                  connect_timeout=1.0)


def test_csv_round_trip_is_atomic(tmp_path: Path, plan_and_serial) -> None:
    rows = plan_and_serial[2]
    out = tmp_path / "s.csv"
    out.write_text("what the user had\n")
    with pytest.raises(AttributeError):
        write_csv([rows[0], None], out)  # type: ignore[list-item]
    assert out.read_text() == "what the user had\n"       # a failed write leaves the old file
    write_csv(rows, out)
    assert [p.name for p in tmp_path.iterdir()] == ["s.csv"]  # no temporary file left
    back = read_csv(out)
    assert list(back[0]) == list(crossval.ROW_KEYS)
    assert _key(back) == _key(rows)
    assert math.isnan(back[0]["frontier_ratio"])           # NaN → empty cell → NaN


# --------------------------------------------------------------------------- the CLI


@pytest.fixture(scope="module")
def demo_files(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    folder = tmp_path_factory.mktemp("sweep-demos")
    paths = []
    for j, (t, q) in enumerate(_demos(3)):
        demo = Demonstration(t=t, q=q, joint_names=("a", "b"), start=0, stop=t.size, source=f"m{j}")
        paths.append(write_npz(folder / f"m{j}.npz", demo))
    return paths


def _lsdp(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "app.cli", *args], cwd=cwd, env=ENV, capture_output=True,
                          text=True, timeout=300)


def test_cli_sweep_end_to_end_with_processes(demo_files: list[Path], tmp_path: Path) -> None:
    out = tmp_path / "sweep.csv"
    raw = ["--raw-lambdas"] if RAW else []
    res = _lsdp("sweep", *map(str, demo_files[:2]), "--lambda1", "0.01:1:2", "--lambda2", "1e-8:1e-5:2",
                "--jobs", "2", "--max-iter", "2", "--target-residual", "5%", "--robot", "none", *raw,
                "-o", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = read_csv(out)
    assert len(rows) == 2 * 2 * 2 and all(r["status"] == "ok" for r in rows)
    assert {(r["lambda1"], r["lambda2"]) for r in rows} == {(a, b) for a in (0.01, 1.0) for b in (1e-8, 1e-5)}
    assert all(r["n_features"] >= 1 and 0 < r["relative_residual"] < 1 and r["frontier_ratio"] > 0.9
               and r["seconds"] > 0 for r in rows)
    assert "8 fits" in res.stdout and "loky (2 processes)" in res.stdout
    assert "target:" in res.stdout and "fits 8/8" in res.stderr


def test_cli_sweep_clsdp_cv_on_a_dask_cluster(demo_files: list[Path], tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    from test_cli import run_here

    out = tmp_path / "cv.csv"
    # a worker process: the demonstrations cross a real (127.0.0.1) connection and arrive deserialised
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        res = run_here("sweep", *map(str, demo_files), "--method", "clsdp", "--cv", "demos",
                       "--lambda1", "0.1,30", "--lambda2", "1e-7", "--max-iter", "2", "--no-frontier",
                       "--robot", "none", *(["--raw-lambdas"] if RAW else []),
                       "--dask", cluster.scheduler_address, "--json", "-o", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    import json

    summary = json.loads(res.stdout)
    assert summary["fits"] == 2 * (1 + 3) and summary["backend"].startswith("dask")
    assert summary["failed"] == 0, summary
    curve = summary["cv_curve"]
    assert [c["n_folds"] for c in curve] == [3, 3] and "cv" in summary["choices"]
    rows = read_csv(out)
    assert [r["kind"] for r in rows[:4]] == ["fit", "cv", "cv", "cv"]
    assert rows[1]["demo"] == "1 2" and rows[1]["fold"] == "demo 0 out"


@pytest.mark.parametrize("args, code, fragment", [
    (["--lambda1", "1:0.1:3", "--lambda2", "1e-6"], 2, "LOW:HIGH:N"),
    (["--lambda1", "a:b", "--lambda2", "1e-6"], 2, "LOW:HIGH:N"),
    (["--lambda1", "0.1", "--lambda2", "1e-6", "--target-residual", "five"], 1, "--target-residual"),
    (["--lambda1", "0.1", "--lambda2", "1e-6", "--method", "clsdp", "--cv", "demos"], 1, "at least 2"),
    (["--lambda1", "0.1", "--lambda2", "1e-6", "--dask", "tcp://127.0.0.1:9", "--dask-timeout", "1"], 1,
     "cannot reach"),
])
def test_cli_sweep_refuses_bad_requests(args, code, fragment, demo_files: list[Path], tmp_path: Path) -> None:
    from test_cli import run_here

    res = run_here("sweep", str(demo_files[0]), "--robot", "none", *args, "-o", str(tmp_path / "x.csv"),
                   cwd=tmp_path)
    assert res.returncode == code, (res.stdout, res.stderr)
    assert fragment in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "x.csv").exists()


# --------------------------------------------------------------------------- the sweep job


@pytest.fixture(scope="module")
def manager(tmp_path_factory: pytest.TempPathFactory) -> Iterator[JobManager]:
    path = tmp_path_factory.mktemp("sweep-jobs") / "session.sqlite"
    t = 0.01 * np.arange(160)
    q = np.stack([np.sin(2 * np.pi * t), -np.sin(2 * np.pi * t) + 0.1 * t], axis=1)
    with Store(path) as s:
        r = s.add_recording(Recording(t=t, q=q, joint_names=("j1", "j2"), sample_rate=100.0,
                                      source="synthetic"))
        s.add_demonstrations(r, [(0, 80), (80, 160)])
    with JobManager(path, spare_workers=0) as m:
        assert m.wait_ready(90)
        yield m


def test_a_sweep_job_reports_rows_and_stores_the_chosen_fit(manager: JobManager) -> None:
    ids = [d.id for d in manager.store.list_demonstrations()]
    run_id = submit_sweep(manager, ids, lambda1s=[0.01, 0.1, 1.0], lambda2s=[1e-6],
                          estimator=FAST, frontier=False, cv="demos")
    run = manager.wait(run_id, 180)
    assert run.status == "done", run.error
    rows = [h for h in run.history if h.get("kind_of_entry") == "sweep row"]
    assert len(rows) == 3 * 2 and {r["task"] for r in rows} == set(range(6))
    assert all(r["status"] == "ok" for r in rows)
    prim = manager.store.primitive_for_run(run_id)
    assert prim.method == "lsdp" and prim.ranking is not None
    assert any("chosen by a sweep of 6 fits" in n for n in prim.notes)
    assert prim.demonstrations[0]["demo_id"] == ids[0]


def test_a_sweep_job_can_be_cancelled(manager: JobManager) -> None:
    ids = [d.id for d in manager.store.list_demonstrations()]
    run_id = submit_sweep(manager, ids[:1], lambda1s=list(np.geomspace(1e-3, 10, 20)), lambda2s=[1e-8, 1e-6],
                          estimator=FAST, frontier=False)
    deadline = 60.0
    import time

    start = time.monotonic()
    while time.monotonic() - start < deadline:
        if manager.store.get_run(run_id).history:
            break
        time.sleep(0.05)
    manager.cancel(run_id)
    run = manager.wait(run_id, 30)
    assert run.status == "cancelled"
    assert manager.store.primitive_for_run(run_id) is None


# --------------------------------------------------------------------------- lsdp train's λ choice


def _model(path: Path) -> dict:
    import json

    return json.loads(path.read_text())


def test_train_target_residual_gives_a_fit_within_it(demo_files: list[Path], tmp_path: Path) -> None:
    from test_cli import run_here

    out = tmp_path / "t.json"
    raw = ["--raw-lambdas"] if RAW else []
    res = run_here("train", str(demo_files[1]), "--robot", "none", "--max-iter", "2", "--lambda2", "1e-9",
                   *raw, "--target-residual", "3%", "-o", str(out), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    model = _model(out)
    t, q = _demos(3)[1]
    sig = np.linalg.norm(q - q.mean(0))
    assert model["metrics"]["residual_norm"] / sig <= 0.03
    assert any("target residual of 3 % of the signal norm" in n for n in model["notes"])
    miss = run_here("train", str(demo_files[1]), "--robot", "none", "--max-iter", "2", *raw,
                    "--target-residual", "1e-9rad", "-o", str(tmp_path / "u.json"), cwd=tmp_path)
    assert miss.returncode == 1 and "reaches 1e-09 rad RMS" in miss.stderr
    assert not (tmp_path / "u.json").exists()


def test_train_choose_knee_and_cv(demo_files: list[Path], tmp_path: Path) -> None:
    from test_cli import run_here

    raw = ["--raw-lambdas"] if RAW else []
    knee = run_here("train", str(demo_files[0]), "--robot", "none", "--max-iter", "2", *raw, "--choose", "knee",
                    "--lambda2-grid", "1e-9:1e-3:7", "-o", str(tmp_path / "k.json"), cwd=tmp_path)
    assert knee.returncode == 0, knee.stderr
    notes = _model(tmp_path / "k.json")["notes"]
    assert any("--choose knee over 7 fits" in n for n in notes)
    cv = run_here("train", str(demo_files[0]), "--robot", "none", "--max-iter", "2", *raw, "--choose", "cv",
                  "--lambda1-grid", "0.01,100", "--lambda2", "1e-8", "--cv-folds", "3",
                  "-o", str(tmp_path / "c.json"), cwd=tmp_path)
    assert cv.returncode == 0, cv.stderr
    model = _model(tmp_path / "c.json")
    assert any("--choose cv over 8 fits" in n for n in model["notes"])   # 2 λ1 × (1 fit + 3 folds)
    bad = run_here("train", str(demo_files[0]), "--robot", "none", "--method", "dmp", "--target-residual", "1%",
                   "-o", str(tmp_path / "d.json"), cwd=tmp_path)
    assert bad.returncode == 1 and "not of --method dmp" in bad.stderr
