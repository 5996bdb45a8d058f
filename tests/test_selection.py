"""λ chosen for the user (app.core.evaluate.selection) and the fits behind it (app.core.evaluate.crossval).

Each rule is tested on signals where the answer is known: a trade-off curve
with a known corner, the smoothing-spline frontier of a noisy signal (whose
knee sits at the noise level), a signal that is exactly three Gaussians (the
sparsest fit within 2 % has three features), demonstrations built from the
same features (held out, they are explained to the noise level).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from app.core.evaluate import crossval
from app.core.evaluate import frontier
from app.core.evaluate import selection
from app.core.lsdp import LSDP
from app.core.evaluate.selection import Tolerance, parse_tolerance

#: The tests give eq. (1)'s raw λ's (the estimators' relative λ's are core's business).
RAW = {"penalty": "raw"} if "penalty" in __import__("inspect").signature(LSDP.__init__).parameters else {}

# --------------------------------------------------------------------------- tolerances and grids


@pytest.mark.parametrize("text, kind, value", [
    ("0.5%", "relative", 0.005), (" 2 % ", "relative", 0.02), ("0.005", "relative", 0.005),
    ("0.01rad", "rms", 0.01), ("1e-3 rad", "rms", 1e-3), ("0.02 rad rms", "rms", 0.02),
    (0.1, "relative", 0.1),
])
def test_parse_tolerance(text, kind, value):
    tol = parse_tolerance(text)
    assert tol.kind == kind and tol.value == pytest.approx(value)


@pytest.mark.parametrize("text", ["", "abc", "-1%", "0%", "5 deg", "1%%"])
def test_parse_tolerance_refuses_bad_text(text):
    with pytest.raises(ValueError, match="tolerance"):
        parse_tolerance(text)


def test_tolerance_holds_on_the_right_key():
    rel, rms = Tolerance("relative", 0.01), Tolerance("rms", 0.1)
    p = {"relative_residual": 0.02, "rms_residual": 0.05}
    assert not rel.holds(p) and rms.holds(p)
    assert not rel.holds({"relative_residual": math.nan})


def test_log_grid():
    g = selection.log_grid(1e-4, 1e-1, 4)
    np.testing.assert_allclose(g, [1e-4, 1e-3, 1e-2, 1e-1])
    assert selection.log_grid(0, 1, 3)[0] == 0 and selection.log_grid(0, 1, 3)[-1] == 1
    assert selection.log_grid(2, 2, 5).tolist() == [2.0]
    with pytest.raises(ValueError):
        selection.log_grid(1, 0.5, 3)


def test_residual_definitions():
    q = np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]])
    assert selection.relative_residual(q, np.tile(q.mean(axis=0), (3, 1))) == pytest.approx(1.0)
    assert selection.relative_residual(q, q) == 0.0
    assert selection.rms_residual(q, q + 0.5) == pytest.approx(0.5)


# --------------------------------------------------------------------------- front and knee


def test_pareto_front_drops_dominated_points():
    x = [1.0, 2.0, 3.0, 2.5, 4.0, np.nan]
    y = [5.0, 3.0, 1.0, 4.0, 1.0, 0.0]
    assert selection.pareto_front(x, y).tolist() == [0, 1, 2]


def _corner_curve(corner_x: float = 10.0, corner_y: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """An L-curve over log acceleration: residual rises steeply left of the corner, hardly right of it."""
    left = np.geomspace(1.0, corner_x, 12)
    right = np.geomspace(corner_x, 1e4, 15)[1:]
    y_left = corner_y + 0.5 * np.log10(corner_x / left)     # smoother than the corner: costly
    y_right = corner_y - 0.01 * np.log10(right / corner_x)  # rougher: buys hardly any residual
    return np.concatenate([left, right]), np.concatenate([y_left, y_right])


def test_knee_is_the_corner_of_an_l_curve():
    x, y = _corner_curve()
    i = selection.knee_index(x, y)
    assert x[i] == pytest.approx(10.0) and y[i] == pytest.approx(0.1)


@settings(max_examples=40, deadline=None)
@given(sx=st.floats(1e-3, 1e3), sy=st.floats(1e-3, 1e3), seed=st.integers(0, 10_000))
def test_knee_invariant_to_units_order_and_dominated_points(sx, sy, seed):
    x, y = _corner_curve()
    rng = np.random.default_rng(seed)
    # dominated extra points (worse on both) and a shuffled order change nothing
    xd, yd = x * rng.uniform(1.1, 3, x.size), y * rng.uniform(1.1, 3, y.size)
    xa, ya = np.concatenate([x, xd]) * sx, np.concatenate([y, yd]) * sy
    perm = rng.permutation(xa.size)
    i = selection.knee_index(xa[perm], ya[perm])
    assert perm[i] == selection.knee_index(x, y)


def test_knee_needs_a_bend():
    with pytest.raises(ValueError, match="at least 3"):
        selection.knee_index([1.0, 2.0], [2.0, 1.0])
    # a front bulging above its chord has no knee (an end point is not one)
    x = np.geomspace(1, 100, 7)
    with pytest.raises(ValueError, match="no bend"):
        selection.knee_index(x, 2.0 - np.log10(x) ** 2 / 4)
    # the LSDP-like Γ: a residual that saturates over decades of tiny accelerations still has its knee
    acc = np.array([0.7, 6.1, 55.0, 287.0, 494.0, 543.0, 619.0])
    res = np.array([5.73, 5.67, 5.15, 2.69, 0.547, 0.198, 0.159])
    assert selection.knee_index(acc, res) == 5


@pytest.mark.parametrize("n, sigma", [(400, 0.01), (700, 0.05)])
def test_knee_of_the_spline_frontier_sits_at_the_noise_level(n, sigma):
    """Discrepancy principle: where smoothing starts to cost residual is where the noise ends."""
    rng = np.random.default_rng(n)
    t = np.linspace(0.0, 2.0, n)
    truth = np.stack([np.sin(2 * np.pi * t), 0.5 * np.cos(3 * t), 0.2 * t**2], axis=1)
    q = truth + sigma * rng.standard_normal(truth.shape)
    fc = frontier.frontier_curve(t, q, n_lams=60)
    points = [{"residual_norm": r, "acceleration_norm": a, "n_features": 1,
               "relative_residual": r / np.linalg.norm(q - q.mean(0))}
              for r, a in zip(fc.residual, fc.acceleration)]
    choice = selection.choose_knee(points)
    noise = sigma * math.sqrt(q.size)
    assert 0.75 < choice.point["residual_norm"] / noise < 1.3
    # in other units (degrees) and time scale (×3 slower) the knee is the same point
    fc2 = frontier.frontier_curve(3 * t, np.degrees(q), lams=fc.lam * 3**3)
    assert selection.knee_index(fc2.acceleration, fc2.residual) == choice.index


# --------------------------------------------------------------------------- target residual


def _spline_points(t, q, lams):
    sig = np.linalg.norm(q - q.mean(0))
    out = []
    for lam in lams:
        fc = frontier.frontier_curve(t, q, [lam])
        out.append({"lambda1": lam, "lambda2": 0.0, "n_features": 5,
                    "residual_norm": fc.residual[0], "relative_residual": fc.residual[0] / sig,
                    "rms_residual": fc.residual[0] / math.sqrt(q.size),
                    "acceleration_norm": fc.acceleration[0]})
    return out


def test_target_on_a_grid_is_the_smoothest_fit_within_the_tolerance():
    t = np.linspace(0, 1, 300)
    q = np.stack([np.sin(4 * t), t**3], axis=1) + 0.01 * np.random.default_rng(0).standard_normal((300, 2))
    lams = np.geomspace(1e-9, 1e-1, 25)
    points = _spline_points(t, q, lams)
    # equal feature counts: the smoothest within 3 % is the largest λ whose residual is below it
    choice = selection.choose_target(points, "3%")
    inside = [p["lambda1"] for p in points if p["relative_residual"] <= 0.03]
    assert choice.reached and choice.lambda1 == max(inside)
    # at one λ2, fewer features win over smoothness (acceleration)
    points[3]["n_features"] = 2
    assert selection.choose_target(points, "3%").index == 3
    # a larger λ2 within the tolerance wins over fewer features (issue 24 #9: smoothest, then sparsest)
    points[1]["lambda2"] = 1e-6
    pick = selection.choose_target(points, "3%")
    assert pick.index == (1 if points[1]["relative_residual"] <= 0.03 else 3) and "λ2" in pick.reason
    # an unreachable target says so and returns the closest fit
    miss = selection.choose_target(points, "1e-6 rad")
    assert not miss.reached and "no fit reaches" in miss.reason
    assert miss.point["rms_residual"] == min(p["rms_residual"] for p in points)


def test_search_target_converges_to_the_root_on_a_monotone_family():
    t = np.linspace(0, 1, 300)
    q = np.stack([np.sin(5 * t), np.cos(2 * t)], axis=1) + 0.02 * np.random.default_rng(3).standard_normal((300, 2))
    sig = np.linalg.norm(q - q.mean(0))
    target = 0.05

    def fit_at(lam):
        fc = frontier.frontier_curve(t, q, [lam])
        return {"n_features": 1, "relative_residual": fc.residual[0] / sig}

    s = selection.search_target(fit_at, Tolerance("relative", target), 1e-10, 1.0, max_fits=30, rtol=0.01)
    exact = frontier.smoothing_spline_at(t, q, target * sig)["lam"]
    assert s.reached and s.point["relative_residual"] <= target
    assert exact / 1.02 < s.lambda1 <= exact * 1.0001


def test_search_target_on_three_gaussians_finds_three_features():
    """The signal is exactly three features: the sparsest LSDP fit within 2 % has three."""
    t = np.linspace(0, 1, 200)

    def b(c):
        return np.exp(-(t - c) ** 2 / (2 * 0.08**2))

    q = np.stack([b(.2) + 0.8 * b(.5) - b(.8), 0.5 * b(.2) - b(.5) + 0.3 * b(.8)], axis=1)

    def fit_at(l1):
        est = crossval.fit_model("lsdp", l1, 1e-9, [t], [q], {"compute_ranking": False, **RAW})
        return crossval.fit_row(est, [t], [q], frontier=False)

    s = selection.search_target(fit_at, "2%", 1e-3, 100.0, max_fits=9)
    assert s.reached and s.point["n_features"] == 3 and s.point["relative_residual"] <= 0.02
    assert all(p["n_features"] >= 3 for p in s.trials if p["relative_residual"] <= 0.02)


def _handwriting(seed: int, unit: float, N: int = 240, T: float = 1.6):
    """A pen trajectory (x, y) of a few written strokes: loops of up to 6 harmonics drifting right."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, T, N)
    u = t / T
    xy = np.zeros((N, 2))
    for k in range(1, 7):
        a, b, ph = rng.normal() / k, rng.normal() / k, rng.uniform(0, 2 * np.pi)
        xy += np.column_stack([a * np.sin(2 * np.pi * k * u + ph), b * np.cos(2 * np.pi * k * u + 0.7 * ph)])
    xy[:, 0] += 2.0 * u
    return t, unit * xy


def test_search_target_lambdas_is_the_smoothest_then_the_sparsest_on_a_known_family():
    """A family whose answer is known: the residual rises with λ2 and λ1, the features fall with λ1."""
    def fit_at(l1, l2):
        return {"relative_residual": 0.002 + 0.01 * (l2 / 1e-4) + 0.003 * (l1 / 1e-2),
                "n_features": int(20 - 4 * math.log10(l1 / 1e-5))}

    s = selection.search_target_lambdas(fit_at, "1%", (1e-5, 1.0), (1e-10, 1.0), max_fits=30)
    # the largest λ2 reachable at the smallest λ1 is ≈ 0.8e-4 (within the bisection's factor 2) …
    assert s.reached and 0.4e-4 <= s.lambda2 <= 0.8e-4 and s.point["relative_residual"] <= 0.01
    # … and λ1 there is the largest that keeps it within 1 % (the sparsest), to the bisection's 10 %
    limit = (0.008 - 0.01 * s.lambda2 / 1e-4) / 0.003 * 1e-2
    assert limit / 1.2 <= s.lambda1 <= limit
    miss = selection.search_target_lambdas(fit_at, "0.1%", (1e-5, 1.0), (1e-10, 1.0))
    assert not miss.reached and len(miss.trials) == 2 and "reaches 0.1 %" in miss.reason
    with pytest.raises(ValueError, match="λ2 bracket"):
        selection.search_target_lambdas(fit_at, "1%", (1e-5, 1.0), (1.0, 1e-3))


def test_target_residual_searches_lambda2_too_and_meets_the_tolerance_on_handwriting():
    """Issue 24 #9: a handwriting-like shape in mm cannot reach 1 % at the default λ2 (bisecting λ1
    alone fails), the search over λ2 too reaches it, and its λ's fit the shape in m the same."""
    t, q_mm = _handwriting(3, unit=50.0)

    def fitter(q):
        def fit_at(l1, l2=None):
            est = crossval.fit_model("lsdp", l1, l2, [t], [q], {"compute_ranking": False})
            return crossval.fit_row(est, [t], [q], frontier=False)
        return fit_at

    alone = selection.search_target(fitter(q_mm), "1%", 1e-5, 0.95, max_fits=3)
    assert not alone.reached
    found = selection.search_target_lambdas(fitter(q_mm), "1%", (1e-5, 0.95), (1e-10, 1e-1))
    assert found.reached and found.point["relative_residual"] <= 0.01
    assert found.lambda2 < LSDP().lambda2        # smoother than this the shape cannot be, at 1 %
    # the chosen fit, re-fitted at its λ's, is within the tolerance (what lsdp train then does)
    est = LSDP(found.lambda1, found.lambda2).fit(t, q_mm)
    assert selection.relative_residual(q_mm, est.predict(t)) <= 0.01
    # the λ's are scale-free: the same λ's give the same fit of the shape in m
    in_m = LSDP(found.lambda1, found.lambda2).fit(t, q_mm / 1000.0)
    assert selection.relative_residual(q_mm / 1000.0, in_m.predict(t)) == pytest.approx(
        selection.relative_residual(q_mm, est.predict(t)), rel=1e-6)


def test_lsdp_train_target_residual_reaches_the_tolerance_by_searching_lambda2(tmp_path) -> None:
    """Issue 24 #9, the CLI: ``lsdp train --target-residual 1%`` on a handwriting-like shape (in
    plausible joint units, rad) writes a model within 1 % (it used to fail: "no λ1 … reaches 1 %")."""
    import json

    from test_cli import run_here

    from app.data.formats import write_npz
    from app.data.recording import Demonstration

    t, q = _handwriting(5, unit=1.5)
    path = write_npz(tmp_path / "pen.npz", Demonstration(t=t, q=q, joint_names=("x", "y"), start=0,
                                                          stop=t.size, source="pen"))
    res = run_here("train", str(path), "--robot", "none", "--target-residual", "1%", "-o",
                   str(tmp_path / "m.json"), cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    model = json.loads((tmp_path / "m.json").read_text())
    assert model["metrics"]["residual_norm"] / np.linalg.norm(q - q.mean(0)) <= 0.01
    assert any("λ's chosen for a target residual of 1 %" in n for n in model["notes"])
    # with λ2 fixed (the default's), the old search alone: it says what to do
    res = run_here("train", str(path), "--robot", "none", "--target-residual", "1%", "--lambda2",
                   str(LSDP().lambda2), "-o", str(tmp_path / "n.json"), cwd=tmp_path)
    assert res.returncode == 1 and "leave it out to search λ2 too" in res.stderr
    assert not (tmp_path / "n.json").exists()


def test_aggregate_means_per_lambda_pair():
    pts = [{"lambda1": 1.0, "lambda2": 2.0, "residual_norm": 1.0, "n_features": 3, "kind": "fit"},
           {"lambda1": 1.0, "lambda2": 2.0, "residual_norm": 3.0, "n_features": 5, "kind": "fit"},
           {"lambda1": 1.0, "lambda2": 2.0, "residual_norm": 9.0, "n_features": 5, "kind": "cv"},
           {"lambda1": 2.0, "lambda2": 2.0, "residual_norm": 7.0, "n_features": 1, "status": "boom"}]
    agg = selection.aggregate(pts)
    assert len(agg) == 1 and agg[0]["residual_norm"] == 2.0 and agg[0]["n_features"] == 4
    assert agg[0]["n_points"] == 2


# --------------------------------------------------------------------------- cross-validation


def test_cv_curve_and_the_one_standard_error_rule():
    pts = []
    # λ1 = 1, 2, 4: held-out errors 0.10 ± small, 0.101 ± small, 0.3; features 9, 5, 2
    for l1, err, feats in ((1.0, 0.100, 9), (2.0, 0.101, 5), (4.0, 0.300, 2)):
        for f, e in enumerate((-0.004, 0.0, 0.004)):
            pts.append({"kind": "cv", "lambda1": l1, "lambda2": 0.5, "n_features": feats,
                        "cv_relative_residual": err + e, "fold": f})
    curve = selection.cv_curve(pts)
    assert len(curve) == 3 and curve.n_folds.tolist() == [3, 3, 3]
    np.testing.assert_allclose(curve.mean, [0.100, 0.101, 0.300])
    np.testing.assert_allclose(curve.se, [0.004 / math.sqrt(3)] * 3)
    assert selection.choose_cv(curve, "min").lambda1 == 1.0
    assert selection.choose_cv(curve, "1se").lambda1 == 2.0     # sparser, within one SE
    with pytest.raises(ValueError, match="cross-validation"):
        selection.cv_curve([{"lambda1": 1, "lambda2": 1, "residual_norm": 1.0}])


def test_sample_folds_partition_the_inner_samples():
    folds = crossval.sample_folds(23, 5)
    tests = np.concatenate([te for _, te in folds])
    assert sorted(tests.tolist()) == list(range(1, 22))
    for tr, te in folds:
        assert 0 in tr and 22 in tr and not set(tr) & set(te)


def _gauss_demos(d: int, noise: float, seed: int = 0, n: int = 160):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n)

    def b(c):
        return np.exp(-(t - c) ** 2 / (2 * 0.1**2))

    demos = []
    for _ in range(d):
        a = rng.uniform(0.6, 1.4, 3)
        q = np.stack([a[0] * b(.25) + a[1] * b(.5) - a[2] * b(.75),
                      -a[1] * b(.5) + 0.4 * a[0] * b(.25)], axis=1)
        demos.append((t, q + noise * rng.standard_normal(q.shape)))
    return demos


def test_project_explains_a_demonstration_built_from_the_models_features():
    t, q = _gauss_demos(1, 0.0)[0]
    est = crossval.fit_model("lsdp", 1e-3, 1e-9, [t], [q], {"compute_ranking": False, **RAW})
    prim = est.primitive_
    # another combination of the same features, 3 s long instead of 1 s: explained exactly
    theta = np.random.default_rng(1).standard_normal(prim.theta.shape)
    other = prim.__class__(**{**_fields(prim), "theta": theta})
    q2 = other.evaluate(t, 0)
    p = crossval.project(prim, 3 * t, q2, lambda2=0.0)
    assert p["relative_residual"] < 1e-6
    # accelerations come back in the demonstration's own (3× slower) time
    assert p["acceleration_norm"] == pytest.approx(np.linalg.norm(other.evaluate(t, 2)) / 9, rel=1e-4)
    with pytest.raises(ValueError, match="joints"):
        crossval.project(prim, t, q2[:, :1])


def _fields(prim):
    import dataclasses

    return {f.name: getattr(prim, f.name) for f in dataclasses.fields(prim)}


def test_leave_one_demonstration_out_for_clsdp():
    """Demonstrations share their three features: held out, each is explained to the noise level,
    unless λ1 is so large that features are missing."""
    demos = _gauss_demos(4, 0.005, seed=2)
    l1s = [0.01, 100.0]
    tasks = crossval.plan("clsdp", 4, l1s, [1e-9], cv="demos",
                          options={"max_iter": 3, **RAW}, frontier=False)
    assert [t.kind for t in tasks[:5]] == ["fit", "cv", "cv", "cv", "cv"]
    assert tasks[1].train == (1, 2, 3) and tasks[1].test == (0,)
    rows = [crossval.run_task(task, demos) for task in tasks]
    assert all(r["status"] == "ok" for r in rows)
    curve = selection.cv_curve(rows)
    sig = np.mean([np.linalg.norm(q - q.mean(0)) for _, q in demos])
    noise_rel = 0.005 * math.sqrt(demos[0][1].size) / sig
    assert curve.mean[0] < 3 * noise_rel             # the shared features explain held-out demos
    assert curve.mean[1] > 5 * curve.mean[0]         # too few features do not
    assert selection.choose_cv(curve).lambda1 == l1s[0]


def test_lsdp_demo_folds_score_the_other_demonstrations_and_sample_folds_hold_out_samples():
    demos = _gauss_demos(2, 0.01, seed=5, n=120)
    tasks = crossval.plan("lsdp", 2, [0.01], [1e-8], cv="demos", options=RAW)
    assert [(t.train, t.test) for t in tasks] == [((0,), (1,)), ((1,), (0,))]
    rows = [crossval.run_task(task, demos) for task in tasks]
    assert all(r["kind"] == "fit" and 0 < r["cv_relative_residual"] < 0.2 for r in rows)
    assert all(math.isfinite(r["frontier_ratio"]) for r in rows)
    tasks = crossval.plan("lsdp", 1, [0.01], [1e-8], cv="samples", k=3, options=RAW)
    assert [t.kind for t in tasks] == ["fit", "cv", "cv", "cv"]
    rows = [crossval.run_task(task, demos[:1]) for task in tasks]
    noise_rel = 0.01 * math.sqrt(demos[0][1].size) / np.linalg.norm(demos[0][1] - demos[0][1].mean(0))
    # held-out samples are predicted to about the noise level
    assert all(0.5 * noise_rel < r["cv_relative_residual"] < 3 * noise_rel for r in rows[1:])


def test_a_failing_fit_is_a_row_not_an_exception():
    demos = _gauss_demos(1, 0.0)
    task = crossval.plan("lsdp", 1, [1.0], [1.0], options={"max_iter": -3, **RAW})[0]
    row = crossval.run_task(task, demos)
    assert row["status"] != "ok" and "max_iter" in row["status"] and math.isnan(row["residual_norm"])


def test_plan_refuses_what_it_cannot_do():
    with pytest.raises(ValueError, match="method"):
        crossval.plan("dmp", 2, [1], [1])
    with pytest.raises(ValueError, match="at least 2"):
        crossval.plan("clsdp", 1, [1], [1], cv="demos")
    with pytest.raises(ValueError, match="cv"):
        crossval.plan("lsdp", 1, [1], [1], cv="loo")


def test_project_applies_a_clsdp_models_joint_signs():
    """Held-out scoring re-fits θ on the model's features: a joint with sign −1 in the model is
    explained with its sign (a flipped demonstration is explained exactly, the unflipped one not)."""
    from app.core.lsdp import CoupledLSDP

    demos = _gauss_demos(3, 0.0, seed=4)
    t = demos[0][0]
    qs = [q for _, q in demos]
    flip = np.ones(qs[0].shape[1])
    flip[0] = -1.0
    prim = CoupledLSDP(max_iter=3, compute_ranking=False).fit(t, [q * flip for q in qs[:2]] + qs[2:]).primitive_
    assert prim.signs is not None and (prim.signs == -1.0).any()
    # a demonstration made of the model's own features, with its joint signs: explained exactly
    theta = np.random.default_rng(3).standard_normal((prim.n_features, 1))
    target = prim.__class__(**{**_fields(prim), "theta": theta, "intercepts": prim.intercepts[:, :1]}).evaluate(t, 0)
    assert crossval.project(prim, t, target, lambda2=0.0)["relative_residual"] < 1e-6
    unsigned = prim.__class__(**{**_fields(prim), "signs": None})
    assert crossval.project(unsigned, t, target, lambda2=0.0)["relative_residual"] > 1e-3
