"""``lsdp train``: relative λ's by default, --raw-lambdas for eq. (1)'s, fit warnings as one line each."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from test_cli import run_here


@pytest.fixture()
def movement_csv(tmp_path: Path) -> Path:
    t = np.linspace(0.0, 2.0, 201)
    q = np.column_stack([np.sin(2 * t), 0.5 * np.cos(3 * t), 0.1 * t])
    path = tmp_path / "move.csv"
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", header="t,a,b,c", comments="")
    return path


def test_train_relative_by_default_raw_on_request(movement_csv: Path, tmp_path: Path) -> None:
    rel = run_here("train", str(movement_csv), "--lambda1", "0.01", "--lambda2", "1e-5", "-o", "rel.json", "--robot", "none",
                   "-q", cwd=tmp_path)
    assert rel.returncode == 0, rel.stderr
    doc = json.loads((tmp_path / "rel.json").read_text())
    pen = doc["penalties"]
    assert pen["mode"] == "relative" and pen["lambda1_relative"] == pytest.approx(0.01)
    assert doc["lambda1"] == pytest.approx(0.01 * pen["lambda1_max"])
    assert doc["lambda2"] == pytest.approx(1e-5 * 2.0 ** 4)
    raw = run_here("train", str(movement_csv), "--lambda1", str(doc["lambda1"]), "--lambda2",
                   str(doc["lambda2"]), "--raw-lambdas", "-o", "raw.json", "-q", "--robot", "none", cwd=tmp_path)
    assert raw.returncode == 0, raw.stderr
    doc2 = json.loads((tmp_path / "raw.json").read_text())
    assert doc2["penalties"]["mode"] == "raw"
    assert doc2["penalties"]["lambda1_relative"] == pytest.approx(0.01, rel=1e-9)
    assert doc2["metrics"]["n_features"] == doc["metrics"]["n_features"]


def test_train_says_when_the_fit_stopped_at_its_cap(movement_csv: Path, tmp_path: Path) -> None:
    res = run_here("train", str(movement_csv), "--max-iter", "1", "--tol", "1e-12", "-o", "m.json", "-q", "--robot", "none",
                   cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if "warning:" in ln]
    assert any("max_iter=1 before converging" in ln and "raise max_iter" in ln for ln in lines), res.stderr
    assert "Traceback" not in res.stderr
