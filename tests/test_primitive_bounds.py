"""Model-file hardening: every number that sets an amount of work is bounded, the
cost of evaluating a model is estimated from its shapes and refused over a budget,
and malformed documents (deep nesting, huge literals) end in PrimitiveError."""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest

from app.core.model import primitive as pm
from app.core.baselines import DMP, RidgeRBF
from app.core.model.primitive import Primitive, PrimitiveError


def _demo(n_samples: int = 201, n_joints: int = 3) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n_samples)
    q = np.column_stack([np.sin((j + 1) * 2.0 * t) + 0.1 * j for j in range(n_joints)])
    return t, q


def _dmp_doc() -> dict:
    t, q = _demo()
    return json.loads(DMP().fit(t, q).primitive_.to_json())


def _rbf_doc(n: int, k: int) -> dict:
    return {
        "format": pm.FORMAT, "schema_version": 1, "basis": pm.BASIS, "method": "lsdp", "coupling": "joint",
        "joint_names": [f"j{i}" for i in range(n)], "t_start": 0.0, "t_end": 1.0, "lambda1": 0.0,
        "lambda2": 0.0, "centers": [[0.5] * k] * n, "widths": [[0.01] * k] * n, "theta": [[1.0] * n] * k,
        "intercepts": [[0.0]] * n, "ranking": None, "metrics": {}, "demonstrations": [], "dmp": None, "notes": [],
    }


@pytest.mark.parametrize(
    ("key", "value", "field"),
    [
        ("substeps", 1e9, "dmp.substeps"),
        ("substeps", 10**40, "dmp.substeps"),
        ("dt", 1e-9, "dmp.dt"),
        ("dt", 0.0, "dmp.dt"),
        ("tau", 1e9, "dmp.tau"),
        ("tau", 1e-300, "dmp.tau"),
        ("alpha_z", 1e300, "dmp.alpha_z"),
        ("t_start", 1e300, "dmp.t_start"),
    ],
)
def test_dmp_numbers_that_set_work_are_bounded(key: str, value: float, field: str) -> None:
    doc = _dmp_doc()
    doc["dmp"][key] = value
    with pytest.raises(PrimitiveError, match=f"'{field}'"):
        Primitive.from_json(json.dumps(doc))


def test_dmp_within_bounds_but_over_the_budget_is_refused_naming_the_driver() -> None:
    doc = _dmp_doc()
    doc["dmp"]["dt"] = 1e-5  # 100 000 rollout steps of 10 sub-steps: within each bound, not the budget
    with pytest.raises(PrimitiveError, match=r"'dmp.dt'.*over the budget"):
        Primitive.from_json(json.dumps(doc))
    doc = _dmp_doc()
    doc["t_end"] = 3000.0  # a domain of 50 min at dt = 5 ms
    with pytest.raises(PrimitiveError, match=r"'t_end'.*steps"):
        Primitive.from_json(json.dumps(doc))


def test_domain_longer_than_a_day_is_refused() -> None:
    doc = _rbf_doc(2, 3)
    doc["t_end"] = 1e6
    with pytest.raises(PrimitiveError, match="'t_end'.*day"):
        Primitive.from_json(json.dumps(doc))


def test_the_issues_70k_centres_and_shapes_over_the_budget_are_refused() -> None:
    with pytest.raises(PrimitiveError, match="'centers': 70,000 features"):
        Primitive.from_dict(_rbf_doc(1, 70_000))
    # within the per-joint bound, but 7 × 6000 basis functions over the budget
    with pytest.raises(PrimitiveError, match="'centers'.*over the budget"):
        Primitive.from_dict(_rbf_doc(7, 6000))
    with pytest.raises(PrimitiveError, match="'joint_names'.*at most 64"):
        Primitive.from_dict(_rbf_doc(65, 1))


def test_trained_primitives_are_well_within_the_budget() -> None:
    t, q = _demo(501, 7)
    for prim in (DMP().fit(t, q).primitive_, RidgeRBF().fit(t, q).primitive_):
        cost = prim.evaluation_cost()
        assert cost.within_budget()
        assert cost.seconds < 0.1 * pm.COST_BUDGET_SECONDS
        assert Primitive.from_json(prim.to_json()) == prim


def test_cost_grows_with_the_shapes() -> None:
    small = Primitive.from_dict(_rbf_doc(2, 10)).evaluation_cost()
    big = Primitive.from_dict(_rbf_doc(2, 100)).evaluation_cost()
    assert big.seconds == pytest.approx(10 * small.seconds)
    doc = _dmp_doc()
    base = Primitive.from_dict(doc).evaluation_cost()
    doc["dmp"]["substeps"] = 100
    more = Primitive.from_dict(doc).evaluation_cost()
    assert more.steps == base.steps and more.seconds > 5 * base.seconds


@pytest.mark.parametrize(
    "text",
    [
        "[" * 100_000,
        '{"a":' * 50_000,
        '{"format": ' + "[" * 5000 + "]" * 5000 + "}",
        "[" + "[]," * 200_000 + "[]]",
    ],
    ids=["brackets", "objects", "deep-field", "many-arrays"],
)
def test_deep_or_huge_documents_are_primitive_errors(text: str) -> None:
    with pytest.raises(PrimitiveError, match="primitive:"):
        Primitive.from_json(text)


def test_nesting_deeper_than_the_bound_inside_a_valid_model_is_refused() -> None:
    doc = _rbf_doc(2, 3)
    deep: list = []
    for _ in range(pm.MAX_DEPTH + 2):
        deep = [deep]
    doc["metrics"] = {"x": deep}
    with pytest.raises(PrimitiveError, match="nested deeper"):
        Primitive.from_json(json.dumps(doc))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('"t_end": 1.0', '"t_end": 1' + "0" * 5000, "not valid JSON"),
        ('"t_end": 1.0', '"t_end": 1e400', "'t_end'"),
        ('"t_end": 1.0', '"t_end": NaN', "'t_end'"),
        ('"lambda1": 0.0', '"lambda1": 1' + "0" * 400, "'lambda1'"),
    ],
    ids=["5000-digits", "1e400", "NaN", "400-digits"],
)
def test_huge_or_non_finite_literals_name_the_field(old: str, new: str, message: str) -> None:
    text = json.dumps(_rbf_doc(2, 3))
    assert old in text
    with pytest.raises(PrimitiveError, match=message):
        Primitive.from_json(text.replace(old, new))


def test_non_utf8_bytes_and_oversized_text_are_refused() -> None:
    with pytest.raises(PrimitiveError, match="not UTF-8"):
        Primitive.from_json(b'{"format": "\xff"}')
    with pytest.raises(PrimitiveError, match="MiB limit"):
        Primitive.from_json(" " * (pm.MAX_MODEL_BYTES + 1))


def test_dmp_far_beyond_its_domain_is_refused_not_rolled_out() -> None:
    prim = Primitive.from_dict(_dmp_doc())
    assert np.all(np.isfinite(prim.evaluate([0.5, 1.5])))  # a little beyond: continues the rollout
    with pytest.raises(PrimitiveError, match="^t: evaluating this DMP up to t = 1e"):
        prim.evaluate([0.0, 1e7])


def test_chunked_evaluation_matches_the_direct_sum_and_bounds_memory() -> None:
    rng = np.random.default_rng(3)
    n, k = 3, 400
    centers = np.sort(rng.uniform(0, 1, (n, k)), axis=1)
    widths = rng.uniform(1e-3, 1e-2, (n, k))
    prim = Primitive(method="lsdp", joint_names=("a", "b", "c"), t_start=0.0, t_end=1.0, lambda1=0.0,
                     lambda2=0.0, centers=centers, widths=widths, theta=rng.normal(size=(k, n)),
                     intercepts=np.zeros((n, 1)), coupling="joint")
    t = np.linspace(0, 1, 5000)  # 5000 × 1200 values: several chunks
    got = prim.evaluate(t, 2)
    d = t[:, None, None] - centers[None]
    psi = (d * d / widths - 1.0) / widths * np.exp(-d * d / (2 * widths))
    np.testing.assert_allclose(got, np.einsum("Nik,ki->Ni", psi, prim.theta), rtol=1e-10, atol=1e-6)
    tracemalloc.start()
    prim.evaluate(np.linspace(0, 1, 10_000), 2)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 100e6  # unchunked: 10 000 × 1200 × 8 B × 4 temporaries ≈ 380 MB
