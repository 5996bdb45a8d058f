"""compare(): the Table-1 rows on the real serves, and format_table."""

from __future__ import annotations

import numpy as np
import pytest

from app.core.evaluate.compare import compare, format_table

KEYS = {"method", "label", "parameters", "n_demos", "lambda1", "lambda2", "per_demo"} | {
    f"{k}_{s}" for k in ("n_parameters", "velocity_norm", "acceleration_norm", "residual_norm",
                         "frontier_ratio", "time") for s in ("mean", "std")}


def test_compare_all_methods_on_serves(serves) -> None:
    # three serves keep this test fast; the benchmark runs all five
    rows = compare(serves[:3])
    assert [r["method"] for r in rows] == ["lsdp", "clsdp", "dmp", "ridge", "frontier"]
    by = {r["method"]: r for r in rows}
    for r in rows:
        assert KEYS <= set(r), r["method"]
        assert r["n_demos"] == 3 and len(r["per_demo"]) == 3
        for k in KEYS:
            if k.endswith(("_mean", "_std")):
                assert np.isfinite(r[k]), (r["method"], k)
        # nothing beats the frontier at its own residual (up to the sampled-vs-integral gap)
        assert r["frontier_ratio_mean"] > 0.97, r["method"]
    # the frontier row sits at LSDP's residual on each serve
    np.testing.assert_allclose([d["residual_norm"] for d in by["frontier"]["per_demo"]],
                               [d["residual_norm"] for d in by["lsdp"]["per_demo"]], rtol=1e-6)
    assert by["frontier"]["frontier_ratio_mean"] == 1.0
    # cLSDP: one parameter count for all demonstrations, one fit time
    assert by["clsdp"]["n_parameters_std"] == 0 and by["clsdp"]["time_std"] == 0
    assert by["clsdp"]["parameters"].isdigit()
    assert by["dmp"]["parameters"] == "11 × 7" and by["ridge"]["parameters"] == "11 × 7"
    text = format_table(rows)
    for label in ("LSDP", "cLSDP", "DMP", "l2-regularised", "frontier"):
        assert label in text
    assert "±" in text and "acc. norm" in text and "vel. norm" in text


def test_compare_baselines_and_frontier(serves) -> None:
    rows = compare(serves, methods=("dmp", "ridge", "frontier"))
    by = {r["method"]: r for r in rows}
    # without LSDP the frontier row is taken at residual 0.6 (issue 2: 451 ± 122)
    assert by["frontier"]["residual_norm_mean"] == pytest.approx(0.6, rel=1e-8)
    assert abs(by["frontier"]["acceleration_norm_mean"] - 451) < 20
    assert by["ridge"]["residual_norm_mean"] == pytest.approx(2.12, abs=0.05)
    assert 1.0 < by["dmp"]["frontier_ratio_mean"] < 1.5
    assert by["ridge"]["frontier_ratio_mean"] == pytest.approx(1.0, abs=0.02)
    rows2 = compare(serves[:2], methods=("frontier",), frontier_residual=1.0)
    assert rows2[0]["residual_norm_mean"] == pytest.approx(1.0, rel=1e-8)
    assert rows2[0]["n_demos"] == 2


def test_compare_rejects_bad_input() -> None:
    t = np.linspace(0, 1, 50)
    q = np.column_stack([np.sin(t), np.cos(t)])
    with pytest.raises(ValueError, match="methods"):
        compare([(t, q)], methods=("promp",))
    with pytest.raises(ValueError, match="at least one"):
        compare([])
    with pytest.raises(ValueError, match="same number of joints"):
        compare([(t, q), (t, q[:, :1])], methods=("ridge",))
    bad = q.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match=r"demos\[1\]"):
        compare([(t, q), (t, bad)], methods=("ridge",))


def test_compare_clsdp_on_demonstrations_of_different_lengths() -> None:
    t1, t2 = np.linspace(0, 1, 150), np.linspace(0, 1.2, 180)
    q1 = np.column_stack([np.sin(3 * t1), np.cos(2 * t1)])
    q2 = 1.1 * np.column_stack([np.sin(3 * t2 / 1.2), np.cos(2 * t2 / 1.2)])
    (row,) = compare([(t1, q1), (t2, q2)], methods=("clsdp",))
    assert row["n_demos"] == 2
    # measured against each demonstration resampled to the model's common grid
    assert row["residual_norm_mean"] < 0.5 and np.isfinite(row["frontier_ratio_mean"])
