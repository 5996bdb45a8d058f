"""Primitive: evaluation, exact JSON round trips, validation naming the field."""

from __future__ import annotations

import json

import numpy as np
import pytest

from app.core.baselines import DMP, RidgeRBF
from app.core.model.primitive import Primitive, PrimitiveError


def _lsdp_like(seed: int = 0) -> Primitive:
    rng = np.random.default_rng(seed)
    n, k = 3, 5
    centers = np.tile(np.sort(rng.uniform(0, 1, k)), (n, 1))
    return Primitive(
        method="lsdp", joint_names=("j1", "j2", "j3"), t_start=0.0, t_end=1.0,
        lambda1=0.3, lambda2=3e-6, centers=centers, widths=np.full((n, k), 0.01 + 0.1 / 3),
        theta=rng.normal(size=(k, n)), intercepts=rng.normal(size=(n, 1)), coupling="joint",
        ranking={"order": [2, 0, 4, 1, 3], "entry_lambda1": [9.5, 3.25, 1.0 / 3, 0.1, 1e-7],
                 "source": "multi-task path", "path": {"x": [0.0, 0.5, 1.0]}},
        metrics={"n_parameters": 15, "residual_norm": 0.1 + 0.2, "peak_velocity": [1.5, 2.0, 0.7]},
        demonstrations=[{"source": "robot_14.txt", "recording_id": 3, "start": 10, "stop": 510,
                         "n_samples": 500}],
        notes=["synthetic"],
    )


def _clsdp_like(seed: int = 1) -> Primitive:
    rng = np.random.default_rng(seed)
    n, k, d = 2, 4, 3
    return Primitive(
        method="clsdp", joint_names=("a", "b"), t_start=0.0, t_end=0.998, lambda1=1.0, lambda2=3e-6,
        centers=rng.uniform(-0.2, 1.2, (n, k)), widths=rng.uniform(0.005, 0.05, (n, k)),
        theta=rng.normal(size=(k, d)), intercepts=rng.normal(size=(n, d)), coupling="demo",
    )


def _smooth(n_samples: int = 200) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 1.0, n_samples)
    q = np.column_stack([np.sin(2 * np.pi * t), 0.5 * np.cos(3 * t), t**3 - t])
    return t, q


def _all_kinds() -> list[Primitive]:
    t, q = _smooth()
    return [_lsdp_like(), _clsdp_like(), RidgeRBF().fit(t, q).primitive_, DMP().fit(t, q).primitive_]


@pytest.mark.parametrize("index", range(4))
def test_json_round_trip_is_exact(index: int) -> None:
    prim = _all_kinds()[index]
    text = prim.to_json()
    back = Primitive.from_json(text)
    assert back == prim
    assert back.to_json() == text
    for name in ("method", "joint_names", "t_start", "t_end", "lambda1", "lambda2", "coupling",
                 "ranking", "metrics", "demonstrations", "notes", "schema_version"):
        assert getattr(back, name) == getattr(prim, name), name
    for name in ("centers", "widths", "theta", "intercepts"):
        np.testing.assert_array_equal(getattr(back, name), getattr(prim, name))
        assert getattr(back, name).shape == getattr(prim, name).shape
    tt = np.linspace(prim.t_start - 0.1, prim.t_end + 0.1, 137)
    for demo in range(prim.n_demos):
        for der in (0, 1, 2):
            np.testing.assert_array_equal(back.evaluate(tt, der, demo), prim.evaluate(tt, der, demo))


def test_model_file_header_and_indent() -> None:
    prim = _lsdp_like()
    doc = json.loads(prim.to_json(indent=2))
    assert doc["format"] == "lsdp-studio/primitive"
    assert doc["schema_version"] == 1
    assert doc["basis"] == "squared exponential"
    assert np.array(doc["centers"]).shape == (3, 5)
    assert Primitive.from_dict(doc) == prim


def test_infinite_metric_is_written_as_null() -> None:
    prim = _lsdp_like()
    prim.metrics["frontier_ratio"] = float("inf")
    doc = json.loads(prim.to_json())
    assert doc["metrics"]["frontier_ratio"] is None


def _mutated(mutate) -> dict:
    doc = _lsdp_like().to_dict()
    mutate(doc)
    return doc


BAD = {
    "newer schema": (lambda d: d.update(schema_version=2), "schema_version"),
    "older schema": (lambda d: d.update(schema_version=0), "schema_version"),
    "schema not int": (lambda d: d.update(schema_version="1"), "schema_version"),
    "format": (lambda d: d.update(format="something/else"), "format"),
    "basis": (lambda d: d.update(basis="cosine"), "basis"),
    "unknown method": (lambda d: d.update(method="promp"), "method"),
    "unknown coupling": (lambda d: d.update(coupling="both"), "coupling"),
    "coupling mismatch": (lambda d: d.update(coupling="demo"), "coupling"),
    "centers shape": (lambda d: d.update(centers=d["centers"][:2]), "centers"),
    "widths shape": (lambda d: d.update(widths=[row[:4] for row in d["widths"]]), "widths"),
    "theta shape": (lambda d: d.update(theta=d["theta"][:4]), "theta"),
    "intercepts shape": (lambda d: d.update(intercepts=[[0.0, 1.0]] * 3), "intercepts"),
    "theta NaN": (lambda d: d["theta"][1].__setitem__(0, float("nan")), "theta"),
    "centers ragged": (lambda d: d["centers"].__setitem__(0, [1.0]), "centers"),
    "t_start inf": (lambda d: d.update(t_start=float("inf")), "t_start"),
    "t_end before start": (lambda d: d.update(t_end=-1.0), "t_end"),
    "negative lambda1": (lambda d: d.update(lambda1=-0.1), "lambda1"),
    "lambda2 string": (lambda d: d.update(lambda2="big"), "lambda2"),
    "zero width": (lambda d: d["widths"][0].__setitem__(0, 0.0), "widths"),
    "joint names": (lambda d: d.update(joint_names=["a", "a", "b"]), "joint_names"),
    "ranking not an object": (lambda d: d.update(ranking=[1, 2]), "ranking"),
    "metrics not an object": (lambda d: d.update(metrics=[1, 2]), "metrics"),
    "ranking order": (lambda d: d["ranking"].update(order=[0, 9, 1, 2, 3]), "ranking.order"),
    "ranking entries": (lambda d: d["ranking"].update(entry_lambda1=[1.0]), "ranking.entry_lambda1"),
    "metric NaN": (lambda d: d["metrics"].update(residual_norm=float("nan")), "metrics"),
    # the path to a nested non-finite number is named exactly
    "nested metric inf": (lambda d: d["metrics"].update(per_demo=[[0.1, 0.2], [0.3, float("inf")]]),
                          r"metrics'\.per_demo\[1\]\[1\]: is inf"),
    "notes": (lambda d: d.update(notes="just one"), "notes"),
    "demonstrations": (lambda d: d.update(demonstrations=[1, 2]), "demonstrations"),
    "dmp on lsdp": (lambda d: d.update(dmp={"tau": 1.0}), "dmp"),
    "signs on coupling joint": (lambda d: d.update(signs=[1.0, -1.0, 1.0]), "signs': only coupling 'demo'"),
}

BAD_SIGNS = {
    "signs shape": ([1.0, -1.0, 1.0], "signs"),
    "signs not ±1": ([1.0, -0.5], r"signs': expected 2 values, each \+1 or -1"),
    "signs zero": ([0.0, 1.0], "signs"),
    "signs NaN": ([float("nan"), 1.0], "signs"),
    "signs not numbers": (["+", "-"], "signs"),
}


@pytest.mark.parametrize("case", sorted(BAD_SIGNS))
def test_signs_are_validated(case: str) -> None:
    value, field = BAD_SIGNS[case]
    doc = _clsdp_like().to_dict()
    doc["signs"] = value
    with pytest.raises(PrimitiveError, match=f"'{field}"):
        Primitive.from_json(json.dumps(doc))


def test_signs_enter_the_model_and_round_trip() -> None:
    """q_i = intercept + signs[i] · Σ θ ψ: a −1 flips joint i's movement around its intercept, in q,
    q̇ and q̈; the file keeps the signs, and a file without them (older, or the paper's model) reads
    as all +1."""
    plain = _clsdp_like()
    assert "signs" not in plain.to_dict() and plain.joint_signs.tolist() == [1.0, 1.0]
    signed = Primitive.from_dict({**plain.to_dict(), "signs": [1, -1]})
    assert signed.joint_signs.tolist() == [1.0, -1.0]
    t = np.linspace(0.0, 0.998, 50)
    for demo in range(3):
        for der in (0, 1, 2):
            a, b = plain.evaluate(t, der, demo), signed.evaluate(t, der, demo)
            np.testing.assert_array_equal(b[:, 0], a[:, 0])
            off = plain.intercepts[1, demo] if der == 0 else 0.0
            np.testing.assert_allclose(b[:, 1] - off, -(a[:, 1] - off), rtol=1e-13, atol=1e-15)
    back = Primitive.from_json(signed.to_json())
    assert back == signed and back.to_dict()["signs"] == [1.0, -1.0]
    assert back != plain


@pytest.mark.parametrize("case", sorted(BAD))
def test_validation_names_the_field(case: str) -> None:
    mutate, field = BAD[case]
    doc = _mutated(mutate)
    text = json.dumps(doc)  # NaN goes through json as the NaN token
    with pytest.raises(PrimitiveError, match=f"'{field}"):
        Primitive.from_json(text)
    assert issubclass(PrimitiveError, ValueError)


@pytest.mark.parametrize("field", ["method", "joint_names", "t_start", "t_end", "lambda1", "lambda2",
                                   "centers", "widths", "theta", "intercepts", "coupling", "ranking",
                                   "metrics", "demonstrations", "dmp", "notes", "format",
                                   "schema_version", "basis"])
def test_missing_field_is_named(field: str) -> None:
    doc = _lsdp_like().to_dict()
    del doc[field]
    with pytest.raises(PrimitiveError, match=f"'{field}': missing"):
        Primitive.from_dict(doc)


def test_dmp_parameters_are_validated() -> None:
    t, q = _smooth()
    doc = DMP().fit(t, q).primitive_.to_dict()
    bad = json.loads(json.dumps(doc))
    del bad["dmp"]["weights"]
    with pytest.raises(PrimitiveError, match="'dmp.weights': missing"):
        Primitive.from_dict(bad)
    bad = json.loads(json.dumps(doc))
    bad["dmp"]["goal"] = [0.0, 1.0]
    with pytest.raises(PrimitiveError, match="'dmp.goal': has shape"):
        Primitive.from_dict(bad)
    bad = json.loads(json.dumps(doc))
    bad["dmp"] = None
    with pytest.raises(PrimitiveError, match="'dmp'"):
        Primitive.from_dict(bad)


def test_not_json_and_not_an_object() -> None:
    with pytest.raises(PrimitiveError, match="not valid JSON"):
        Primitive.from_json("{nope")
    with pytest.raises(PrimitiveError, match="JSON object"):
        Primitive.from_json("[1, 2]")


@pytest.mark.parametrize("index", range(4))
def test_derivatives_match_finite_differences(index: int) -> None:
    prim = _all_kinds()[index]
    h = 1e-5
    tt = np.linspace(prim.t_start + 0.01, prim.t_end - 0.01, 97)
    for demo in range(prim.n_demos):
        q0 = prim.evaluate(tt, 0, demo)
        qd = prim.evaluate(tt, 1, demo)
        qdd = prim.evaluate(tt, 2, demo)
        fd1 = (prim.evaluate(tt + h, 0, demo) - prim.evaluate(tt - h, 0, demo)) / (2 * h)
        fd2 = (prim.evaluate(tt + h, 1, demo) - prim.evaluate(tt - h, 1, demo)) / (2 * h)
        assert np.max(np.abs(fd1 - qd)) <= 1e-5 * max(1.0, np.max(np.abs(qd)))
        assert np.max(np.abs(fd2 - qdd)) <= 1e-5 * max(1.0, np.max(np.abs(qdd)))
        assert q0.shape == (tt.size, prim.n_joints)


def test_evaluate_formula_and_arguments() -> None:
    prim = _clsdp_like()
    t = np.array([0.123, 0.5])
    psi = np.exp(-((t[:, None, None] - prim.centers[None]) ** 2) / (2 * prim.widths[None]))  # (N, n, k)
    expected = prim.intercepts[:, 2] + np.einsum("Nik,k->Ni", psi, prim.theta[:, 2])
    np.testing.assert_allclose(prim.evaluate(t, demo=2), expected, rtol=1e-13)
    assert prim.evaluate(0.3).shape == (1, 2)
    with pytest.raises(ValueError, match="derivative"):
        prim.evaluate(t, derivative=3)
    with pytest.raises(ValueError, match="demo"):
        prim.evaluate(t, demo=3)
    with pytest.raises(ValueError, match="demo"):
        _lsdp_like().evaluate(t, demo=1)
    with pytest.raises(ValueError, match="non-finite"):
        prim.evaluate([0.1, np.nan])
    assert prim.n_joints == 2 and prim.n_features == 4 and prim.n_demos == 3


def test_constructor_validates_too() -> None:
    with pytest.raises(PrimitiveError, match="'theta'"):
        Primitive(method="ridge", joint_names=("a",), t_start=0, t_end=1, lambda1=0, lambda2=0,
                  centers=[[0.5]], widths=[[0.1]], theta=[[1.0, 2.0]], intercepts=[[0.0]],
                  coupling="joint")


@pytest.mark.parametrize("coupled", [False, True])
def test_fitted_lsdp_primitives_round_trip(coupled: bool) -> None:
    from app.core.lsdp import LSDP, CoupledLSDP

    t, q = _smooth()
    model = CoupledLSDP().fit(t, [q, 0.9 * q + 0.05]) if coupled else LSDP().fit(t, q)
    prim = model.primitive_
    text = prim.to_json()
    back = Primitive.from_json(text)
    assert back == prim and back.to_json() == text
    assert back.ranking is not None and back.ranking["order"] == prim.ranking["order"]
    for demo in range(prim.n_demos):
        for der in (0, 1, 2):
            np.testing.assert_array_equal(back.evaluate(t, der, demo), prim.evaluate(t, der, demo))
        kwargs = {"demo": demo} if coupled else {}
        np.testing.assert_allclose(back.evaluate(t, 0, demo), model.predict(t, **kwargs), atol=1e-12)


def test_design_is_the_signed_feature_blocks_evaluate_sums() -> None:
    """design(t, d)[i] @ θ[:, j] + intercept (d = 0) is evaluate(t, d, j)[:, i], signs included."""
    signed = Primitive.from_dict({**_clsdp_like().to_dict(), "signs": [1, -1]})
    t = np.linspace(0.0, 0.998, 40)
    for der in (0, 1, 2):
        X = signed.design(t, der)
        assert X.shape == (2, 40, 4)
        for j in range(3):
            q = np.einsum("ink,k->ni", X, signed.theta[:, j]) + (signed.intercepts[:, j] if der == 0 else 0.0)
            np.testing.assert_allclose(q, signed.evaluate(t, der, j), rtol=1e-12, atol=1e-12)
