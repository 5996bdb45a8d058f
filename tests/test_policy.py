"""The policy over task conditions (app.policy): regression, posture correction, file, conditions."""

from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core import Primitive
from app.policy import (Condition, ConditionError, PolicyError, fit_policy, parse_condition, pin_posture,
                        policy_from_json, policy_to_json, query_policy, read_condition_csv)
from app.policy.conditions import conditions_of, demo_keys_of, parse_context
from app.policy.policy import PHASE_GRID, _trajectories, relative_residual


def base_primitive(theta: np.ndarray, intercepts: np.ndarray, *, seed: int = 0, T: float = 1.0,
                   signs: np.ndarray | None = None) -> Primitive:
    """A cLSDP primitive on random features with the given θ (p, d) and intercepts (n, d)."""
    rng = np.random.default_rng(seed)
    p, _ = theta.shape
    n = intercepts.shape[0]
    centers = rng.uniform(-0.1 * T, 1.1 * T, (n, p))
    widths = (rng.uniform(0.05, 0.25, (n, p)) * T) ** 2
    return Primitive(method="clsdp", joint_names=tuple(f"j{i + 1}" for i in range(n)), t_start=0.0, t_end=T,
                     lambda1=0.1, lambda2=1e-6, centers=centers, widths=widths, theta=theta,
                     intercepts=intercepts, coupling="demo", signs=signs)


def linear_family(d: int, m: int, n: int = 3, p: int = 6, seed: int = 0) -> tuple[Primitive, np.ndarray]:
    """d demonstrations whose θ and intercepts are exact affine functions of a condition in R^m."""
    rng = np.random.default_rng(seed)
    C = rng.normal(size=(d, m))
    A, b = rng.normal(size=(p + n, m)), rng.normal(size=p + n)
    Z = C @ A.T + b
    return base_primitive(Z[:, :p].T, Z[:, p:].T, seed=seed), C


def values(m: int) -> Condition:
    return Condition("values", labels=tuple(f"c{i + 1}" for i in range(m)))


# --------------------------------------------------------------------------- regression


@settings(max_examples=8, deadline=None)
@given(d=st.integers(3, 8), m=st.integers(1, 3), seed=st.integers(0, 10_000))
def test_linear_demonstrations_are_reproduced(d: int, m: int, seed: int) -> None:
    """θ and intercepts that are exact affine functions of c: ridge reproduces them, anywhere."""
    base, C = linear_family(d, m, seed=seed)
    pol = fit_policy(base, values(m), C, estimator="ridge", alpha=1e-12)
    Z = pol.demonstration_parameters()
    for j in range(d):
        z, _ = pol.predict(C[j])
        np.testing.assert_allclose(z, Z[j], atol=1e-5 * (1 + np.abs(Z).max()))
    # between and beyond the demonstrations too: the affine map through them
    c_new = C.mean(axis=0) + np.random.default_rng(seed + 1).normal(size=m)
    z_new, _ = pol.predict(c_new)
    if d > m:  # the affine map is determined by the demonstrations
        coef = np.linalg.lstsq(np.column_stack([np.ones(d), C]), Z, rcond=None)[0]
        np.testing.assert_allclose(z_new, np.concatenate([[1.0], c_new]) @ coef, atol=1e-5 * (1 + np.abs(Z).max()))
    if d > m + 1:  # held out, the others still determine it
        assert pol.selection["lodo"]["ridge"]["mean"] < 1e-4


def test_ridge_with_small_alpha_returns_a_demonstrations_own_theta() -> None:
    """Not linear data, but d ≤ m + 1: ridge of small α interpolates, so it returns each θ_j at c_j."""
    rng = np.random.default_rng(3)
    d, m, n, p = 3, 2, 4, 5
    base = base_primitive(rng.normal(size=(p, d)), rng.normal(size=(n, d)), seed=3)
    C = rng.normal(size=(d, m))
    pol = fit_policy(base, values(m), C, estimator="ridge", alpha=1e-10)
    for j in range(d):
        q = pol.query(C[j])
        np.testing.assert_allclose(q.primitive.theta[:, 0], base.theta[:, j], atol=1e-6)
        np.testing.assert_allclose(q.primitive.intercepts[:, 0], base.intercepts[:, j], atol=1e-6)


def test_auto_picks_by_leave_one_out_and_says_so() -> None:
    base, C = linear_family(6, 2, seed=5)
    pol = fit_policy(base, values(2), C, estimator="auto")
    sel = pol.selection
    assert sel["picked_by"] == "auto" and set(sel["lodo"]) == {"ridge", "gp"}
    assert sel["estimator"] == min(sel["lodo"], key=lambda e: sel["lodo"][e]["mean"])
    assert sel["estimator"] == pol.estimator == "ridge"  # exact affine data: ridge's held-out error is ~0
    assert len(sel["lodo"]["gp"]["per_demo"]) == 6


def test_gp_std_grows_away_from_the_demonstrations_and_mean_falls_back() -> None:
    rng = np.random.default_rng(7)
    d, m = 7, 2
    C = rng.uniform(-1, 1, size=(d, m))
    Z = np.column_stack([np.sin(2 * C[:, 0]) + C[:, 1] ** 2, np.cos(C.sum(axis=1)), C[:, 0] * C[:, 1]])
    base = base_primitive(Z[:, :2].T, Z[:, 2:].T, seed=7)
    pol = fit_policy(base, values(m), C, estimator="gp")
    _, s_near = pol.predict(C[0])
    z_far, s_far = pol.predict(C[0] + 100.0)
    assert np.all(s_far > s_near)
    np.testing.assert_allclose(z_far, Z.mean(axis=0), atol=1e-6)  # prior mean = the demonstrations' mean


def test_condition_units_do_not_matter() -> None:
    """Conditions in other units (scaled, shifted): the same predictions (inputs are standardised)."""
    rng = np.random.default_rng(11)
    d, m = 6, 2
    C = rng.normal(size=(d, m))
    base = base_primitive(rng.normal(size=(4, d)), rng.normal(size=(2, d)), seed=11)
    c = C.mean(axis=0) + 0.3
    for est in ("ridge", "gp"):
        a = fit_policy(base, values(m), C, estimator=est).predict(c)
        b = fit_policy(base, values(m), 1000.0 * C - 5.0, estimator=est).predict(1000.0 * c - 5.0)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-5, atol=1e-8)
        np.testing.assert_allclose(a[1], b[1], rtol=1e-4, atol=1e-8)


# --------------------------------------------------------------------------- the posture correction


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), kind=st.sampled_from(["start", "end"]), flip=st.booleans(),
       metric=st.sampled_from(["parameters", "movement", "demonstrations"]))
def test_posture_correction_hits_the_posture_exactly(seed: int, kind: str, flip: bool, metric: str) -> None:
    rng = np.random.default_rng(seed)
    n, p, d = 3, 5, 4
    signs = np.where(rng.random(n) < 0.5, -1.0, 1.0) if flip else None
    base = base_primitive(rng.normal(size=(p, d)), rng.normal(size=(n, d)), seed=seed, T=2.0, signs=signs)
    t_pin = 0.0 if kind == "start" else 2.0
    C = np.stack([base.evaluate([t_pin], demo=j)[0] for j in range(d)])
    cond = Condition(kind, labels=base.joint_names, units="rad")
    pol = fit_policy(base, cond, C, estimator="ridge", correction=metric)
    assert pol.correction == metric and pol.selection["correction"] == metric
    target = C.mean(axis=0) + 0.1 * rng.normal(size=n)
    q = pol.query(target)
    np.testing.assert_allclose(q.primitive.evaluate([t_pin])[0], target, atol=1e-9)
    assert q.correction is not None
    # least change in its metric: the plain intercept shift also hits the posture, never with less change
    z0, _ = pol.predict(target)
    z1 = np.concatenate([q.primitive.theta[:, 0], q.primitive.intercepts[:, 0]])
    shift_only = z0.copy()
    shift_only[p:] += q.correction
    grid = np.linspace(0.0, 2.0, 200)
    if metric == "parameters":
        assert np.linalg.norm(z1 - z0) <= np.linalg.norm(shift_only - z0) + 1e-12
    elif metric == "movement":
        moved = [np.linalg.norm(_trajectories(base, (z - z0)[None], grid)) for z in (z1, shift_only)]
        assert moved[0] <= moved[1] * (1 + 1e-6) + 1e-12


def test_auto_correction_is_chosen_by_leave_one_out() -> None:
    rng = np.random.default_rng(8)
    n, p, d = 2, 6, 6
    base = base_primitive(rng.normal(size=(p, d)), rng.normal(size=(n, d)), seed=8)
    C = np.stack([base.evaluate([0.0], demo=j)[0] for j in range(d)])
    pol = fit_policy(base, Condition("start", labels=base.joint_names), C, estimator="ridge")
    by = pol.selection["lodo"]["ridge"]["by_correction"]
    assert set(by) == {"parameters", "movement", "demonstrations"}
    assert pol.correction == min(by, key=by.get) and pol.selection["correction_picked_by"] == "auto"
    again = policy_from_json(policy_to_json(pol))
    assert again.correction == pol.correction
    np.testing.assert_allclose(again.query(C[1]).primitive.theta, pol.query(C[1]).primitive.theta, atol=1e-12)
    values_pol = fit_policy(base, values(2), C + 1.0, estimator="ridge")
    assert values_pol.correction is None and "by_correction" not in values_pol.selection["lodo"]["ridge"]


def test_two_demonstrations_are_enough() -> None:
    rng = np.random.default_rng(12)
    base = base_primitive(rng.normal(size=(4, 2)), rng.normal(size=(3, 2)), seed=12)
    C = np.stack([base.evaluate([0.0], demo=j)[0] for j in range(2)])
    pol = fit_policy(base, Condition("start", labels=base.joint_names), C)
    assert pol.correction in ("parameters", "movement")
    q = pol.query(C.mean(axis=0))
    np.testing.assert_allclose(q.primitive.evaluate([0.0])[0], C.mean(axis=0), atol=1e-9)
    with pytest.raises(PolicyError, match="at least 3 demonstrations"):
        fit_policy(base, Condition("start", labels=base.joint_names), C, correction="demonstrations")


def test_samples_spread_with_the_std_and_meet_the_posture() -> None:
    rng = np.random.default_rng(4)
    n, p, d = 2, 5, 6
    base = base_primitive(rng.normal(size=(p, d)), rng.normal(size=(n, d)), seed=4)
    C = np.stack([base.evaluate([0.0], demo=j)[0] for j in range(d)])
    pol = fit_policy(base, Condition("start", labels=base.joint_names), C, estimator="gp")
    near, far = C.mean(axis=0), C.mean(axis=0) + 50 * (C.max(axis=0) - C.min(axis=0))
    a, b = pol.samples(near, 16), pol.samples(far, 16)
    assert a.shape == (16, 100, 2)
    np.testing.assert_allclose(a[:, 0, :], np.broadcast_to(near, (16, 2)), atol=1e-9)  # every draw starts there
    assert b.std(axis=0).mean() > a.std(axis=0).mean()


def test_pin_posture_is_the_minimum_norm_change() -> None:
    rng = np.random.default_rng(2)
    base = base_primitive(rng.normal(size=(6, 2)), rng.normal(size=(3, 2)), seed=2)
    z = rng.normal(size=9)
    target = rng.normal(size=3)
    z1, r = pin_posture(base, z, 0.3, target)
    A = np.hstack([base.design(np.array([0.3]))[:, 0, :], np.eye(3)])
    np.testing.assert_allclose(A @ z1, target, atol=1e-12)
    np.testing.assert_allclose(z1 - z, np.linalg.pinv(A) @ r, atol=1e-10)


# --------------------------------------------------------------------------- queries and their errors


def test_query_is_an_ordinary_primitive_and_range_is_checked() -> None:
    base, C = linear_family(5, 2, seed=1)
    pol = fit_policy(base, values(2), C, estimator="gp", robot="wam7")
    q = query_policy(pol, C.mean(axis=0))
    again = Primitive.from_json(q.primitive.to_json())
    assert again == q.primitive and again.n_demos == 1 and again.method == "clsdp"
    assert q.std.shape == (3,) and np.all(q.std > 0)
    span = C.max(axis=0) - C.min(axis=0)
    near = C.max(axis=0) + 0.2 * span  # within 25 %
    assert query_policy(pol, near).outside == []
    far = C.max(axis=0) + np.array([0.3, 0.0]) * span
    with pytest.raises(PolicyError, match=r"c1 = .* outside .*--extrapolate"):
        query_policy(pol, far)
    assert [o.label for o in query_policy(pol, far, extrapolate=True).outside] == ["c1"]
    with pytest.raises(PolicyError, match="robot 'wam7', not 'ur5'"):
        query_policy(pol, C[0], robot="ur5")
    with pytest.raises(PolicyError, match="3 value.*has 2"):
        query_policy(pol, [1.0, 2.0, 3.0])
    with pytest.raises(PolicyError, match="NaN"):
        query_policy(pol, [np.nan, 0.0])


def test_fit_refuses_bad_input() -> None:
    base, C = linear_family(4, 2)
    with pytest.raises(PolicyError, match="at least 2 demonstrations"):
        fit_policy(base_primitive(np.ones((2, 1)), np.zeros((3, 1))), values(2), C[:1])
    with pytest.raises(PolicyError, match=r"shape \(3, 2\), expected \(4, m\)"):
        fit_policy(base, values(2), C[:3])
    bad = C.copy()
    bad[2, 1] = np.nan
    with pytest.raises(PolicyError, match="demonstration 3, dimension 2"):
        fit_policy(base, values(2), bad)
    with pytest.raises(PolicyError, match="start posture has 3 values"):
        fit_policy(base, Condition("start"), C)
    with pytest.raises(PolicyError, match="cLSDP"):
        lsdp = Primitive(method="lsdp", joint_names=("a",), t_start=0, t_end=1, lambda1=0, lambda2=0,
                         centers=[[0.5]], widths=[[0.1]], theta=[[1.0]], intercepts=[[0.0]], coupling="joint")
        fit_policy(lsdp, values(2), C)
    with pytest.raises(PolicyError, match="estimator 'svm'"):
        fit_policy(base, values(2), C, estimator="svm")


# --------------------------------------------------------------------------- the file


@pytest.mark.parametrize("estimator", ["ridge", "gp"])
def test_policy_file_round_trips(estimator: str) -> None:
    base, C = linear_family(5, 2, seed=4)
    pol = fit_policy(base, values(2), C, estimator=estimator, robot="wam7")
    text = policy_to_json(pol)
    again = policy_from_json(text)
    assert policy_to_json(again) == text
    for c in (C[0], C.mean(axis=0) + 0.1):
        for a, b in zip(pol.predict(c), again.predict(c)):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    assert again.robot == "wam7" and again.condition == pol.condition


@functools.lru_cache(maxsize=1)
def _doc_text() -> str:
    base, C = linear_family(4, 2, seed=9)
    return policy_to_json(fit_policy(base, values(2), C, estimator="gp"))


def _doc() -> dict:
    return json.loads(_doc_text())


@pytest.mark.parametrize("edit, fragment", [
    (lambda d: d.update(schema_version=2), "newer than this version"),
    (lambda d: d.update(format="lsdp-studio/primitive"), "expected 'lsdp-studio/policy'"),
    (lambda d: d.pop("regression"), "'regression': missing"),
    (lambda d: d["conditions"].pop(), "field 'conditions': has shape"),
    (lambda d: d["conditions"][0].__setitem__(0, "x"), "field 'conditions'"),
    (lambda d: d["regression"]["params"].__setitem__("length_scale", -1.0), "length_scale"),
    (lambda d: d["regression"].__setitem__("estimator", "svm"), "regression.estimator"),
    (lambda d: d["features"].__setitem__("theta", [[1.0]]), "field 'features'"),
    (lambda d: d["condition"].__setitem__("kind", "middle"), "condition.kind"),
    (lambda d: d.update(robot=7), "field 'robot'"),
])
def test_damaged_policy_files_are_refused(edit, fragment: str) -> None:
    doc = _doc()
    edit(doc)
    with pytest.raises(PolicyError, match=fragment.replace("(", r"\(").replace(".", r"\.")):
        policy_from_json(json.dumps(doc))


def test_policy_text_is_bounded_and_checked() -> None:
    doc = _doc()
    text = json.dumps(doc)
    with pytest.raises(PolicyError, match="not valid JSON"):
        policy_from_json(text[: len(text) // 2])
    with pytest.raises(PolicyError, match="nested too deeply|more arrays"):
        policy_from_json("[" * 100_000 + "]" * 100_000)
    with pytest.raises(PolicyError, match="larger than"):
        policy_from_json(" " * (25 * 2**20))
    doc["conditions"][0][0] = float("nan")  # Python's json reads NaN: the field check refuses it
    with pytest.raises(PolicyError, match="field 'conditions': contains a non-finite value"):
        policy_from_json(json.dumps(doc))
    with pytest.raises(PolicyError, match="expected JSON text"):
        policy_from_json(None)  # type: ignore[arg-type]


# --------------------------------------------------------------------------- conditions


def test_condition_specs() -> None:
    assert parse_condition("start").kind == "start" and parse_condition(" end ").kind == "end"
    c = parse_condition("frame:racket@0.6")
    assert (c.frame, c.time, c.spec) == ("racket", 0.6, "frame:racket@0.6")
    for bad in ("middle", "frame:racket", "frame:@0.5", "frame:racket@soon", "frame:racket@-1", "frame:r@nan"):
        with pytest.raises(ConditionError):
            parse_condition(bad)


def test_start_and_end_conditions_of_demonstrations() -> None:
    t = np.linspace(0, 1, 11)
    qs = [np.column_stack([t + k, -t * k]) for k in range(3)]
    cond, C = conditions_of(Condition("start"), [t] * 3, qs, ("a", "b"))
    np.testing.assert_array_equal(C, [q[0] for q in qs])
    assert cond.labels == ("a", "b") and cond.units == "rad"
    _, C = conditions_of(Condition("end"), [t] * 3, qs, ("a", "b"))
    np.testing.assert_array_equal(C, [q[-1] for q in qs])
    with pytest.raises(ConditionError, match="needs a robot"):
        conditions_of(parse_condition("frame:racket@0.5"), [t] * 3, qs, ("a", "b"))


class _Arm:
    """A planar two-link arm (unit links): fk of joint angles, for the frame condition's plumbing."""

    name = "planar"

    def fk_path(self, q: np.ndarray, frame: str) -> np.ndarray:
        if frame != "tip":
            raise KeyError(frame)
        a, b = q[:, 0], q[:, 0] + q[:, 1]
        return np.column_stack([np.cos(a) + np.cos(b), np.sin(a) + np.sin(b), np.zeros(len(q))])


def test_frame_condition_takes_the_posture_at_T() -> None:
    t = np.linspace(0, 1, 101)
    qs = [np.column_stack([k * t, np.full_like(t, 0.5)]) for k in (0.0, 1.0, 2.0)]
    cond, C = conditions_of(parse_condition("frame:tip@0.5"), [t] * 3, qs, ("a", "b"), robot=_Arm())
    expect = _Arm().fk_path(np.array([[0.5 * k, 0.5] for k in (0.0, 1.0, 2.0)]), "tip")
    np.testing.assert_allclose(C, expect, atol=1e-12)
    assert cond.labels == ("tip.x", "tip.y", "tip.z") and cond.units == "m"
    with pytest.raises(ConditionError, match="lasts only"):
        conditions_of(parse_condition("frame:tip@2"), [t] * 3, qs, ("a", "b"), robot=_Arm())
    with pytest.raises(ConditionError, match="no frame 'elbow'"):
        conditions_of(parse_condition("frame:elbow@0.1"), [t] * 3, qs, ("a", "b"), robot=_Arm())


def test_condition_csv() -> None:
    keys = demo_keys_of(["data/robot_14.txt", "data/robot_15.txt", "data/robot_16.txt"])
    cond, C = read_condition_csv("demo,x,y\nrobot_16,5,6\n1,1,2\nrobot_15.txt,3,4\n", keys)
    np.testing.assert_array_equal(C, [[1, 2], [3, 4], [5, 6]])
    assert cond.labels == ("x", "y") and cond.kind == "values"
    _, C = read_condition_csv("1,0.5\n2,0.7\n3,0.9\n", keys)  # no header
    assert C.shape == (3, 1)
    for text, fragment in [
        ("demo,x,y\n1,1,2\n2,3\n3,5,6\n", "row 3 has 1 value(s), expected 2"),
        ("demo,x\n1,1\n2,nan\n3,2\n", "row 3, field 'x': nan is not a finite number"),
        ("demo,x\n1,1\n2,abc\n3,2\n", "row 3, field 'x': expected a number"),
        ("demo,x\n1,1\n2,2\n", "no row for demonstration(s) [3]"),
        ("demo,x\n1,1\n1,2\n3,3\n", "repeats demonstration 1"),
        ("demo,x\n1,1\n2,2\n9,3\n", "9 is not a demonstration"),
        ("demo,x\n1,1\n2,2\nrobot_99,3\n", "'robot_99' matches no demonstration"),
        ("", "no rows"),
    ]:
        with pytest.raises(ConditionError, match=fragment.replace("(", r"\(").replace(")", r"\)")
                           .replace("[", r"\[").replace("]", r"\]")):
            read_condition_csv(text, keys, path="c.csv")


def test_context_parsing() -> None:
    np.testing.assert_array_equal(parse_context("1, -2,3.5", 3), [1, -2, 3.5])
    with pytest.raises(ConditionError, match="2 value"):
        parse_context("1,2", 3)
    with pytest.raises(ConditionError, match="finite"):
        parse_context("1,inf,2", 3)


def test_relative_residual_and_grid() -> None:
    q = np.column_stack([np.sin(np.linspace(0, 3, PHASE_GRID))])
    assert relative_residual(q, q) == 0.0
    assert relative_residual(np.full_like(q, q.mean()), q) == pytest.approx(1.0)


_LEAVES = st.one_of(st.none(), st.booleans(), st.integers(-10**20, 10**20), st.floats(allow_nan=True),
                    st.text(max_size=5), st.just([]), st.just({}), st.just([[1.0, 2.0]]))


@settings(max_examples=30, deadline=None)
@given(path_seed=st.integers(0, 10**6), leaf=_LEAVES)
def test_any_damaged_field_is_a_policy_error(path_seed: int, leaf: object) -> None:
    """Replace one value anywhere in a valid policy document: a valid policy or a PolicyError, nothing else."""
    doc = _doc()
    rng = np.random.default_rng(path_seed)
    node: object = doc
    parent, key = None, None
    for _ in range(int(rng.integers(1, 5))):
        if isinstance(node, dict) and node:
            k = list(node)[int(rng.integers(len(node)))]
        elif isinstance(node, list) and node:
            k = int(rng.integers(len(node)))
        else:
            break
        parent, key, node = node, k, node[k]  # type: ignore[index]
    if parent is None:
        return
    parent[key] = leaf  # type: ignore[index]
    try:
        policy_from_json(json.dumps(doc))
    except PolicyError:
        pass


def test_demonstration_order_does_not_matter() -> None:
    base, C = linear_family(5, 2, seed=13)
    perm = np.array([3, 0, 4, 1, 2])
    shuffled = Primitive.from_dict({**base.to_dict(), "theta": base.theta[:, perm].tolist(),
                                    "intercepts": base.intercepts[:, perm].tolist()})
    c = C.mean(axis=0) + 0.2
    for est in ("ridge", "gp"):
        a = fit_policy(base, values(2), C, estimator=est).predict(c)
        b = fit_policy(shuffled, values(2), C[perm], estimator=est).predict(c)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-9)
