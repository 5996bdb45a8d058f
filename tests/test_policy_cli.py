"""``lsdp policy fit`` / ``lsdp policy query`` end to end (in-process through app.cli.main)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.core import Primitive
from app.data.formats import write_npz
from app.data.recording import Demonstration
from app.data.synthetic import SESSION_MOVES, teach_in_session
from test_cli import assert_user_error, run_here


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """Three serves of the built-in session at 100 Hz (100 samples each): quick cLSDP fits."""
    rec = teach_in_session(0)
    out = tmp_path_factory.mktemp("policy_demos")
    paths = []
    for k, m in enumerate(SESSION_MOVES[:3]):
        sl = slice(m.start_index - 25, m.start_index + 475, 5)
        q = rec.q[sl]
        demo = Demonstration(t=0.01 * np.arange(q.shape[0]), q=q, joint_names=rec.joint_names,
                             start=sl.start, stop=sl.stop, source=f"serve{k + 1}")
        paths.append(write_npz(out / f"serve{k + 1}.npz", demo))
    return paths


@pytest.fixture(scope="module")
def policy_file(demos: list[Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    cwd = tmp_path_factory.mktemp("policy")
    res = run_here("policy", "fit", *map(str, demos), "-q", "-o", "p.json", cwd=cwd)
    assert res.returncode == 0, res.stderr
    assert "picked by leave-one-demonstration-out error" in res.stdout
    assert "ridge" in res.stdout and "gp" in res.stdout
    return cwd / "p.json"


def test_fit_and_query_start_posture(policy_file: Path, demos: list[Path], tmp_path: Path) -> None:
    doc = json.loads(policy_file.read_text())
    assert doc["format"] == "lsdp-studio/policy" and doc["robot"] == "wam7"
    assert doc["condition"]["kind"] == "start" and len(doc["conditions"]) == 3
    C = np.array(doc["conditions"])
    c = C.mean(axis=0)
    res = run_here("policy", "query", str(policy_file), f"--context={','.join(map(str, c.tolist()))}", "-o", "m.json",
                   cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "predictive std" in res.stdout and "corrected to start exactly" in res.stdout
    prim = Primitive.from_json((tmp_path / "m.json").read_text())
    np.testing.assert_allclose(prim.evaluate([prim.t_start])[0], c, atol=1e-9)
    assert prim.n_demos == 1 and prim.method == "clsdp"


def test_query_errors(policy_file: Path, tmp_path: Path) -> None:
    C = np.array(json.loads(policy_file.read_text())["conditions"])
    far = C.max(axis=0) + 0.5 * (C.max(axis=0) - C.min(axis=0)) + 0.01
    ctx = f"--context={','.join(map(str, far.tolist()))}"
    assert_user_error(run_here("policy", "query", str(policy_file), ctx, "-o", "m.json", cwd=tmp_path),
                      "outside the demonstrations", "--extrapolate")
    assert not (tmp_path / "m.json").exists()
    res = run_here("policy", "query", str(policy_file), ctx, "--extrapolate", "-o", "m.json", cwd=tmp_path)
    assert res.returncode == 0 and "extrapolating" in res.stderr
    assert_user_error(run_here("policy", "query", str(policy_file), "--context", "-1,2", "-o", "x.json",
                               cwd=tmp_path), "2 value(s)", "has 7")  # a leading minus is a value, not an option
    mid = ",".join(map(str, C.mean(axis=0)[:-1].tolist())) + ",nan"
    assert_user_error(run_here("policy", "query", str(policy_file), f"--context={mid}", "-o", "x.json",
                               cwd=tmp_path), "value 7", "finite")
    assert_user_error(run_here("policy", "query", str(policy_file), f"--context={mid}", "--robot", "ur5",
                               "-o", "x.json", cwd=tmp_path), "robot 'wam7', not 'ur5'")
    doc = json.loads(policy_file.read_text())
    doc["schema_version"] = 9
    (tmp_path / "new.json").write_text(json.dumps(doc))
    assert_user_error(run_here("policy", "query", "new.json", "--context=1", "-o", "x.json", cwd=tmp_path),
                      "new.json", "newer", "upgrade")
    (tmp_path / "cut.json").write_text(policy_file.read_text()[:500])
    assert_user_error(run_here("policy", "query", "cut.json", "--context=1", "-o", "x.json", cwd=tmp_path),
                      "cut.json", "not valid JSON")
    assert not (tmp_path / "x.json").exists()


def test_fit_errors(demos: list[Path], tmp_path: Path) -> None:
    files = list(map(str, demos))
    assert_user_error(run_here("policy", "fit", files[0], "-q", "-o", "p.json", cwd=tmp_path),
                      "at least 2 demonstrations, got 1")
    assert_user_error(run_here("policy", "fit", *files, "--context", "middle", "-o", "p.json", cwd=tmp_path),
                      "expected start, end, frame:NAME@T")
    (tmp_path / "c.csv").write_text("demo,target\n1,0.5\n2\n3,0.9\n")
    assert_user_error(run_here("policy", "fit", *files, "-q", "--context", "c.csv", "-o", "p.json", cwd=tmp_path),
                      "c.csv: row 3 has 0 value(s), expected 1")
    (tmp_path / "c.csv").write_text("demo,target\n1,0.5\n2,nan\n3,0.9\n")
    assert_user_error(run_here("policy", "fit", *files, "-q", "--context", "c.csv", "-o", "p.json", cwd=tmp_path),
                      "row 3, field 'target'", "not a finite number")
    (tmp_path / "c.csv").write_text("demo,target\n1,0.5\n2,0.7\n")
    assert_user_error(run_here("policy", "fit", *files, "-q", "--context", "c.csv", "-o", "p.json", cwd=tmp_path),
                      "no row for demonstration(s) [3]")
    assert not (tmp_path / "p.json").exists()


def test_fit_with_user_values_and_query(demos: list[Path], tmp_path: Path) -> None:
    """A CSV of values per demonstration (rows by file stem): the policy's condition is those values."""
    (tmp_path / "c.csv").write_text("demo,speed\nserve2,2.0\nserve1,1.0\nserve3,3.0\n")
    res = run_here("policy", "fit", *map(str, demos), "-q", "--context", "c.csv", "--estimator", "ridge",
                   "-o", "p.json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "ridge (as asked" in res.stdout
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["conditions"] == [[1.0], [2.0], [3.0]] and doc["condition"]["labels"] == ["speed"]
    res = run_here("policy", "query", "p.json", "--context", "2.5", "-o", "m.json", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "corrected" not in res.stdout
    Primitive.from_json((tmp_path / "m.json").read_text())
