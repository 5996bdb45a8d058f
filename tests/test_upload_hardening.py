"""An uploaded model is stored only after it evaluates (issue 12, item 1)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.core.baselines import DMP, RidgeRBF
from app.ui.export.panel import load_model


def _ridge_doc() -> dict:
    t = np.linspace(0, 1, 80)
    return json.loads(RidgeRBF(n_features=3).fit(t, np.column_stack([np.sin(t), t])).primitive_.to_json())


def test_a_model_whose_positions_overflow_is_refused() -> None:
    doc = _ridge_doc()
    doc["theta"] = [[1e308, 1e308]] * 3
    doc["centers"] = [[0.5, 0.5, 0.5]] * 2
    with pytest.raises(ValueError, match=r"^big.json: the primitive evaluates to inf for joint 'q1'"):
        load_model("big.json", json.dumps(doc).encode())


def test_the_issues_dmp_with_1e9_substeps_is_refused_before_any_work() -> None:
    t = np.linspace(0, 1, 60)
    doc = json.loads(DMP(n_basis=4).fit(t, np.column_stack([np.sin(t), t])).primitive_.to_json())
    doc["dmp"]["substeps"] = 1e9
    with pytest.raises(ValueError, match=r"^dmp.json: field 'dmp.substeps'"):
        load_model("dmp.json", json.dumps(doc).encode())


def test_nan_accelerations_still_load_so_that_the_check_can_show_fail() -> None:
    doc = _ridge_doc()
    doc["widths"] = [[1e-300] * 3] * 2  # positions finite, accelerations NaN: loaded, then FAIL
    prim = load_model("nan.json", json.dumps(doc).encode())
    from app.core.evaluate.joint_limits import check_limits

    assert not check_limits(prim, vel_limits=10.0).ok
