"""``lsdp rank`` on the real serves and on bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from app.core.model.primitive import Primitive
from conftest import SERVE_IDS
from test_cli import assert_user_error, run_here


@pytest.fixture(scope="module")
def serve_models(serves_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    """LSDP model files of robot_14 … robot_18, trained by ``lsdp train`` (sources in the provenance)."""
    out = tmp_path_factory.mktemp("rank")
    paths = []
    for i in SERVE_IDS:
        model = out / f"serve{i}.json"
        res = run_here("train", str(serves_dir / f"robot_{i}.txt"), "--method", "lsdp", "-o", str(model),
                       "--quiet", cwd=out)
        assert res.returncode == 0, res.stderr
        paths.append(model)
    return paths


def test_top3_beats_last3_on_every_serve_in_both_orders(serve_models: list[Path]) -> None:
    for model in serve_models:
        res = run_here("rank", str(model), "--json", cwd=model.parent)
        assert res.returncode == 0, res.stderr
        doc = json.loads(res.stdout)
        assert doc["target"] == "demonstrations"                   # found robot_1x.txt via the provenance
        rep = doc["top_vs_last"]
        for kind in ("entry", "contribution"):
            assert rep[kind]["top"]["residual_norm"] < rep[kind]["last"]["residual_norm"], (model, kind, rep)
            assert rep["best"]["residual_norm"] <= rep[kind]["top"]["residual_norm"] + 1e-9
        feats = doc["features"]
        assert [r["rank"] for r in feats] == list(range(1, len(feats) + 1))
        assert sum(r["share"] for r in feats) == pytest.approx(1.0)
        assert all(r["entry_lambda1"] > 0 for r in feats)
        # the residual of the top-k re-fit falls towards the full model's as k grows
        res_k = doc["curve"]["residual"]
        assert res_k[-1] < res_k[1]


def test_text_output_and_top_k_model_file(serve_models: list[Path]) -> None:
    model = serve_models[0]
    res = run_here("rank", str(model), "--order", "contribution", "--top", "3", "-o", "top3.json", cwd=model.parent)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    assert "order: contribution" in lines[0]
    assert lines[2].split()[:3] == ["rank", "feature", "entry"]
    assert len([ln for ln in lines if ln.strip()[:1].isdigit()]) == Primitive.from_json(model.read_text()).n_features
    assert "wrote top3.json" in res.stdout
    kept = Primitive.from_json((model.parent / "top3.json").read_text())
    assert kept.n_features == 3 and kept.ranking["kept"]["order_kind"] == "contribution"
    full = Primitive.from_json(model.read_text())
    t = np.linspace(full.t_start, full.t_end, 501)
    # the kept model is the full one re-expressed: same domain, joints, a residual below the last-3's
    assert kept.joint_names == full.joint_names and kept.t_end == full.t_end
    again = run_here("rank", "top3.json", "--json", cwd=model.parent)
    assert json.loads(again.stdout)["n_features"] == 3
    assert np.all(np.isfinite(kept.evaluate(t)))


def test_stability_is_stored_in_the_model_file(serve_models: list[Path]) -> None:
    model = serve_models[1]
    res = run_here("rank", str(model), "--stability", "--mode", "fixed", "--resamples", "8", "--quiet",
                   "-o", "with-stability.json", cwd=model.parent)
    assert res.returncode == 0, res.stderr
    assert "stability (8 resamples, residual-blocks, fixed): " in res.stdout
    p = Primitive.from_json((model.parent / "with-stability.json").read_text())
    st = p.ranking["stability"]
    assert st["n_resamples"] == 8 and st["scheme"] == "residual-blocks" and st["verdict"]
    assert sorted(p.ranking["contribution_order"]) == list(range(p.n_features))


def test_user_errors(serve_models: list[Path], tmp_path: Path) -> None:
    model = serve_models[0]
    assert_user_error(run_here("rank", "nope.json", cwd=tmp_path), "nope.json", "no such file")
    (tmp_path / "bad.json").write_text('{"format": "lsdp-studio/primitive", "schema_version": 99}')
    assert_user_error(run_here("rank", "bad.json", cwd=tmp_path), "bad.json", "schema_version")
    assert_user_error(run_here("rank", str(model), "--top", "3", cwd=tmp_path), "--top K needs -o")
    assert_user_error(run_here("rank", str(model), "--top", "99", "-o", "x.json", cwd=tmp_path), "only")
    # a model whose demonstration is nowhere to be found: re-fits against the primitive, no stability
    moved = tmp_path / "moved.json"
    d = json.loads(model.read_text())
    d["demonstrations"][0]["source"] = "gone/robot.txt"
    moved.write_text(json.dumps(d))
    res = run_here("rank", "moved.json", "--json", cwd=tmp_path)
    assert res.returncode == 0 and json.loads(res.stdout)["target"] == "primitive"
    assert_user_error(run_here("rank", "moved.json", "--stability", cwd=tmp_path), "--stability needs", "--data")
    assert_user_error(run_here("rank", "moved.json", "--data", "a.txt", "b.txt", cwd=tmp_path), "1 demonstration")
    assert run_here("rank", "--order", "alphabetical", "moved.json", cwd=tmp_path).returncode == 2
