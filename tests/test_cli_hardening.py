"""The ``lsdp`` commands under hostile input and a hostile file system (issue 12):
atomic writes that name the file, no blocking on a FIFO, segment refuses to
overwrite, a read-only output directory found before the fit, and model files
over the cost budget or with NaN derivatives refused."""

from __future__ import annotations

import json
import os
import resource
import subprocess
from pathlib import Path

import numpy as np
import pytest

from app.core.baselines import DMP, RidgeRBF
from app.data.formats import write_npz
from app.data.synthetic import teach_in_session
from test_cli import ENV, LSDP, assert_user_error, run_here


@pytest.fixture(scope="module")
def stream(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first 20 s of the built-in session at 100 Hz (three serves)."""
    rec = teach_in_session(0)
    step = 5
    keep = slice(0, 20 * 500, step)
    from app.data.recording import Recording

    small = Recording(t=rec.t[keep] - rec.t[0], q=rec.q[keep], joint_names=rec.joint_names, sample_rate=100.0,
                      source="session", name="session")
    path = tmp_path_factory.mktemp("stream") / "session.npz"
    write_npz(path, small)
    return path


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    t = np.linspace(0, 1, 101)
    q = np.column_stack([0.3 * np.sin(2 * t + j) for j in range(7)])
    path = tmp_path_factory.mktemp("model") / "ridge.json"
    path.write_text(RidgeRBF().fit(t, q).primitive_.to_json())
    return path


def test_segment_refuses_to_overwrite_unless_forced(stream: Path, tmp_path: Path) -> None:
    out = tmp_path / "demos"
    first = run_here("segment", str(stream), "-d", "2", "-o", str(out), "--robot", "none", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    files = sorted(out.glob("*.npz"))
    assert len(files) == 2
    files[1].write_bytes(b"the user's own file")
    again = run_here("segment", str(stream), "-d", "2", "-o", str(out), "--robot", "none", cwd=tmp_path)
    assert_user_error(again, str(files[0]), "and 1 more", "--force")
    assert files[1].read_bytes() == b"the user's own file"
    forced = run_here("segment", str(stream), "-d", "2", "-o", str(out), "--robot", "none", "--force",
                      cwd=tmp_path)
    assert forced.returncode == 0, forced.stderr
    assert files[1].read_bytes()[:2] == b"PK"
    assert not [p for p in out.iterdir() if p.name.startswith(".lsdp-tmp-")]


def test_train_finds_a_read_only_output_directory_before_the_fit(stream: Path, tmp_path: Path, read_only_dir: Path) -> None:
    ro = read_only_dir
    res = run_here("train", str(stream), "--method", "lsdp", "--robot", "none", "-o", str(ro / "m.json"),
                   cwd=tmp_path)
    assert_user_error(res, f"{ro}/m.json", "cannot write")
    assert "iteration" not in res.stderr  # refused before the first iteration


def test_export_over_an_existing_file_under_a_size_limit_keeps_it(model: Path, tmp_path: Path) -> None:
    out = tmp_path / "checked.json"
    out.write_text("previous export\n")

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (2000, 2000))

    res = subprocess.run([*LSDP, "export", str(model), "--force", "--no-collision", "-o", str(out)], env=ENV,
                         capture_output=True, text=True, timeout=120, preexec_fn=limit, cwd=tmp_path)
    assert_user_error(res, str(out), "File too large", "previous file is unchanged")
    assert out.read_text() == "previous export\n"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".lsdp-tmp-")]


def test_a_fifo_is_refused_by_every_reading_command(tmp_path: Path) -> None:
    fifo = tmp_path / "stream.txt"
    os.mkfifo(fifo)
    for args in (("train", str(fifo), "-o", "x.json"), ("compare", str(fifo)),
                 ("segment", str(fifo), "-d", "1", "-o", "d"), ("export", str(fifo))):
        res = run_here(*args, cwd=tmp_path)
        assert_user_error(res, str(fifo), "FIFO")


def test_export_fails_a_model_with_nan_accelerations(tmp_path: Path) -> None:
    n, k = 7, 3
    doc = json.loads(RidgeRBF(n_features=k).fit(np.linspace(0, 1, 50),
                                                np.zeros((50, n)) + 0.1).primitive_.to_json())
    doc["widths"] = [[1e-300] * k] * n
    doc["theta"] = [[0.01] * n] * k
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(doc))
    res = run_here("export", str(path), "-o", str(tmp_path / "out.json"), cwd=tmp_path)
    assert_user_error(res, "violation", "not exported")
    assert "not a finite number" in res.stdout  # the limit check fails (collisions may still pass)
    assert not (tmp_path / "out.json").exists()


def test_export_refuses_a_model_over_the_cost_budget_naming_the_field(tmp_path: Path) -> None:
    t = np.linspace(0, 1, 101)
    doc = json.loads(DMP().fit(t, np.column_stack([np.sin(t * (j + 1)) for j in range(7)])).primitive_.to_json())
    for key, value in (("substeps", 1e9), ("dt", 1e-9), ("tau", 1e9)):
        bad = json.loads(json.dumps(doc))
        bad["dmp"][key] = value
        path = tmp_path / f"{key}.json"
        path.write_text(json.dumps(bad))
        res = run_here("export", str(path), cwd=tmp_path)
        assert_user_error(res, str(path), f"'dmp.{key}'")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    assert_user_error(run_here("export", str(deep), cwd=tmp_path), str(deep), "nested too deeply")
