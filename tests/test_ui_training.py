"""The training, ranking and export panels (issue 6) with a real viser server
(port 0), a real JobManager worker process and a temporary store.

Everything is driven through the functions the GUI callbacks call
(``panel.train``, ``panel.cancel``, ``panel.lambda_changed``,
``panel.show_run``, ``ranking.select_feature``, ``safety.request_download`` /
``confirm_download``, ``safety.upload``). No timed assertions: waits have
generous timeouts and only guard against hangs.
"""

from __future__ import annotations

import json
import os
import signal
import time
import urllib.request
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.ui_helpers import make_dashboard, wait_for

pytestmark = pytest.mark.timeout(240)

#: generous: the machine may be busy; these only stop a hang.
RUN_TIMEOUT = 120.0


# ---------------------------------------------------------------- test methods
# Module-level so the spawned worker can import them ("test_ui_training:...").


def slow_fit(spec: Any, callback: Any) -> Any:
    """A method that iterates (reporting progress) until cancelled or 60 s pass."""
    t0 = time.time()
    i = 0
    while time.time() - t0 < 60.0:
        i += 1
        info = {"iteration": i, "cost": 10.0 / i, "residual": 1.0 / i, "n_features": 50 - min(i, 40),
                "seconds": time.time() - t0, "progress": min(99.0, i / 10.0)}
        if callback(info) is False:
            break
        time.sleep(0.02)
    raise RuntimeError("slow_fit stopped")


def failing_fit(spec: Any, callback: Any) -> Any:
    raise ValueError("demonstration too short for this test method")


@pytest.fixture(scope="module")
def methods() -> Any:
    from app.jobs.spec import register_method, unregister_method

    register_method("slowtest", slow_fit)
    register_method("failtest", failing_fit)
    yield
    unregister_method("slowtest")
    unregister_method("failtest")


# ---------------------------------------------------------------- data helpers


def small_movement(robot: Any, n: int = 100, seconds: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth serve-like movement inside the limits, n samples over ``seconds``."""
    t = np.arange(n) * (seconds / n)
    s = 0.5 - 0.5 * np.cos(np.pi * t / t[-1])
    q = robot.home[None, :] + np.outer(s, np.linspace(0.4, -0.4, robot.n_joints))
    q = q + 0.05 * np.sin(2 * np.pi * t / seconds)[:, None] * np.linspace(1, -1, robot.n_joints)[None, :]
    return t, q


def add_small_demo(ds: Any, n: int = 100, name: str = "small") -> int:
    """Store a short recording with one demonstration and select it; return the demo id."""
    from app.data.recording import Recording

    t, q = small_movement(ds.robot, n)
    rec_id = ds.store.add_recording(
        Recording(t=t, q=q, joint_names=tuple(ds.robot.joint_names), sample_rate=n / 1.0, name=name)
    )
    (demo_id,) = ds.store.add_demonstrations(rec_id, [(0, n)])
    ds.dash.select(rec_id, demo_id)
    return int(demo_id)


def fast_lsdp_settings(panel: Any) -> None:
    """Small but real LSDP settings (a few seconds on a busy 2-core machine)."""
    panel.method.value = "LSDP (selected demonstration)"
    panel.n_init.value = 15
    panel.max_iter.value = 4
    panel.tol.value = 1e-3


def exceeding_primitive(robot: Any) -> Any:
    """A 1-s primitive whose wrist moves far too fast (acceleration limit exceeded)."""
    from app.core import Primitive

    n = robot.n_joints
    k = 3
    centers = np.tile(np.array([0.3, 0.5, 0.7]), (n, 1))
    widths = np.full((n, k), 0.002)  # σ = 45 ms: sharp bumps
    theta = np.zeros((k, n))
    theta[1, n - 1] = 0.8  # 0.8 rad bump on the last joint
    return Primitive(
        method="ridge", joint_names=tuple(robot.joint_names), t_start=0.0, t_end=1.0,
        lambda1=0.0, lambda2=1e-4, centers=centers, widths=widths, theta=theta,
        intercepts=np.asarray(robot.home, dtype=float).reshape(n, 1), coupling="joint",
        metrics={"n_parameters": k * n},
    )


def panel_of(ds: Any) -> Any:
    panel = getattr(ds.dash, "training_panel", None)
    assert panel is not None, "attach_part2 did not attach app.ui.train.panel"
    return panel


@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory, methods: Any) -> Any:
    """One dashboard with the part-2 panels and a warm worker, shared by the tests."""
    path = tmp_path_factory.mktemp("live") / "s.sqlite"
    with make_dashboard(path, attach=True) as ds:
        assert ds.jobs is not None, "app.jobs has no JobManager"
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        yield ds
        panel_of(ds).close()


# ---------------------------------------------------------------- tests


def test_panel_controls_and_lambda_display(live: Any) -> None:
    panel = panel_of(live)
    assert panel.log_l1.label == "log10 λ1" and panel.log_l2.label == "log10 λ2"
    assert panel.train_button.label == "Train" and panel.cancel_button.label == "Cancel"
    assert panel.safety.download_button.label == "Download model"
    assert 0.0 <= panel.progress.value <= 100.0
    panel.log_l1.value = -0.5  # a server-side set runs the same callback
    panel.log_l2.value = -6.0
    assert wait_for(lambda: "λ1 = **0.316**" in panel.lambda_line.content, 5)
    assert "λ2 = **1e-06**" in panel.lambda_line.content
    # the run uses exactly what is shown (issue 10, exact λ): 0.316, not 10 ** -0.5
    assert panel.lambda1 == 0.316 and panel.lambda2 == 1e-06
    assert wait_for(lambda: panel.l1_text.value == "0.316" and panel.l2_text.value == "1e-06", 5)
    # a typed λ is used exactly; the slider follows to its nearest step
    panel.set_lambda("l2", "2.7e-6")
    assert panel.lambda2 == 2.7e-06 and panel.settings().lambda2 == 2.7e-06
    assert panel.log_l2.value == pytest.approx(-5.57) and panel.l2_text.value == "2.7e-06"
    assert "λ2 = **2.7e-06**" in panel.lambda_line.content
    with pytest.raises(ValueError, match="λ1: expected a number"):
        panel.set_lambda("l1", "abc")
    with pytest.raises(ValueError, match="λ2: expected a finite number >= 0"):
        panel.set_lambda("l2", "-1")
    panel.log_l2.value = -6.0
    assert wait_for(lambda: panel.lambda2 == 1e-06, 5)
    s = panel.settings()
    assert s.method == "lsdp" and {"tol", "max_iter", "n_init", "init", "init_width_factor"} <= set(s.options)
    panel.method.value = "DMP (selected demonstration)"
    assert panel.settings().options == {"n_basis": 10} and panel.settings().lambda1 == 0.0
    panel.method.value = "RidgeRBF (selected demonstration)"
    assert panel.settings().options == {"n_features": 10}
    panel.method.value = "LSDP (selected demonstration)"


def test_panel_starts_with_and_reloads_the_estimators_defaults(live: Any) -> None:
    from app.core import LSDP, CoupledLSDP

    panel = panel_of(live)
    panel.load_defaults("lsdp")
    lsdp = LSDP()
    assert panel.lambda1 == pytest.approx(lsdp.lambda1, rel=0.03)
    assert panel.lambda2 == pytest.approx(lsdp.lambda2, rel=0.03)
    opts = panel.settings().options
    assert opts["n_init"] == lsdp.n_init and opts["tol"] == lsdp.tol
    assert opts["init_width_factor"] == lsdp.init_width_factor and opts["max_iter"] == lsdp.max_iter
    panel.load_defaults("clsdp")
    clsdp = CoupledLSDP()
    assert panel.lambda1 == pytest.approx(clsdp.lambda1, rel=0.03)
    assert panel.settings().options["n_init"] == clsdp.n_init
    panel.load_defaults("lsdp")
    assert panel.lambda1 == pytest.approx(lsdp.lambda1, rel=0.03)


def test_lsdp_run_completes_is_stored_shown_ranked_and_exported(live: Any) -> None:
    from app.core import Primitive

    ds, panel = live, panel_of(live)
    demo_id = add_small_demo(ds)
    fast_lsdp_settings(panel)
    panel.log_l1.value = -1.0
    panel.log_l2.value = -6.0
    run_id = panel.train()
    assert run_id is not None
    assert panel.wait_shown(run_id, RUN_TIMEOUT), ds.store.get_run(run_id)
    run = ds.store.get_run(run_id)
    assert run.status == "done" and list(run.demo_ids) == [demo_id]
    assert run.lambda1 == pytest.approx(0.1) and run.lambda2 == pytest.approx(1e-6)
    assert run.options["n_init"] == 15 and run.options["max_iter"] == 4
    assert run.history, "the run's per-iteration history is stored"
    prim = ds.store.primitive_for_run(run_id)
    assert prim is not None and prim.method == "lsdp" and prim.n_features > 0
    # shown: ghost (the dashboard's pinned primitive), progress, live line, table, selector
    assert ds.dash._pinned is not None and ds.dash._pinned[1] == run_id
    assert ds.dash._clip.q_ghost is not None
    assert panel.progress.value == 100.0
    assert f"run #{run_id} done" in panel.live_line.content
    assert f"<td>{run_id}</td>" in panel.runs_html.content and ">done<" in panel.runs_html.content
    assert panel.run_selector.value.startswith(f"#{run_id} ")
    # ranking: the path and the ranked list; selecting a feature draws its basis
    rk = panel.ranking
    assert rk.run_id == run_id and len(rk.rows) == prim.n_features
    assert rk.path is not None and rk.plot.visible
    entered = int(np.isfinite(rk.path.entry_x).sum())
    assert entered >= 1
    # x, one curve per feature, one dashed entry marker per feature that enters
    assert len(rk.plot.data) == len(rk.plot.series) == 1 + prim.n_features + entered
    marker = np.asarray(rk.plot.data[-1])
    assert np.isfinite(marker).sum() == 2 and rk.plot.series[-1]["dash"]
    top = rk.rows[0]["feature"]
    label = next(o for o in rk.feature.options if f"feature {top} " in o)
    rk.feature.value = label  # the dropdown's own callback
    assert wait_for(lambda: rk.selected == top, 5)
    assert np.isfinite(ds.dash.plots._basis).any()
    assert rk.plot.series[1 + top]["width"] == max(s.get("width", 0) for s in rk.plot.series[1:])
    # export: the check ran; the JSON sent loads back to the same primitive
    assert panel.safety.report is not None and panel.safety.run_id == run_id
    result = panel.safety.request_download(None)
    if result == "confirm":  # only if this primitive happens to exceed a limit
        result = panel.safety.confirm_download(None)
    assert result == "sent"
    name, data = panel.safety.last_download
    assert name.endswith(".json") and Primitive.from_json(data.decode()) == prim


def test_clsdp_trains_on_the_selected_set(live: Any) -> None:
    from app.data.recording import Recording

    ds, panel = live, panel_of(live)
    t, q = small_movement(ds.robot, 100)
    # cLSDP's first pass fits the joints' average (METHOD-NOTES #8): give it one
    q = q + 0.3 * np.sin(np.pi * t / t[-1])[:, None]
    q2 = ds.robot.home[None, :] + 0.8 * (q - ds.robot.home[None, :])
    rec_id = ds.store.add_recording(Recording(
        t=np.arange(200) / 100.0, q=np.vstack([q, q2]), joint_names=tuple(ds.robot.joint_names),
        sample_rate=100.0, name="two moves"))
    demo_ids = ds.store.add_demonstrations(rec_id, [(0, 100), (100, 200)])
    ds.dash.select(rec_id, demo_ids[0])
    fast_lsdp_settings(panel)
    panel.method.value = "cLSDP (selected set)"
    panel.log_l1.value = -2.0
    try:
        assert panel.demo_ids_for("clsdp") == list(demo_ids)
        assert "2 demonstration(s)" in panel.data_line.content
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT), ds.store.get_run(run_id)
    finally:
        panel.method.value = "LSDP (selected demonstration)"
    prim = ds.store.primitive_for_run(run_id)
    assert prim.method == "clsdp" and prim.coupling == "demo" and prim.n_demos == 2
    assert prim.n_features > 0, prim.metrics
    assert list(ds.store.get_run(run_id).demo_ids) == list(demo_ids)
    assert panel.safety.report is not None and panel.safety.report.n_movements == 2
    rk = panel.ranking
    assert rk.run_id == run_id and len(rk.rows) == prim.n_features and rk.path is not None
    rk.select_feature(rk.rows[0]["feature"])
    assert np.isfinite(ds.dash.plots._basis).any()
    rk.select_feature(None)
    assert not np.isfinite(ds.dash.plots._basis).any()


def test_warm_refit_on_release_is_debounced(live: Any) -> None:
    ds, panel = live, panel_of(live)
    lsdp_runs = [r for r in ds.store.list_runs() if r.method == "lsdp" and r.status == "done"]
    if not lsdp_runs:
        pytest.skip("needs the finished LSDP run of test_lsdp_run_completes_...")
    base_run = max(lsdp_runs, key=lambda r: r.id)
    base = base_run.id
    ds.dash.select(ds.store.get_demonstration(base_run.demo_ids[0]).recording_id, base_run.demo_ids[0])
    panel.method.value = "LSDP (selected demonstration)"
    assert panel.warm_base() == base
    n_before = len(ds.store.list_runs())
    panel.refit_box.value = True
    try:
        for v in (-0.9, -0.8, -0.7):  # a drag: three values within the debounce time
            panel.log_l1.value = v
            panel.lambda_changed(from_user=True)
        assert wait_for(lambda: len(ds.store.list_runs()) > n_before, 10)
        time.sleep(0.6)  # no second run from the same drag
        runs = ds.store.list_runs()
        assert len(runs) == n_before + 1
        refit = max(runs, key=lambda r: r.id)
        assert refit.options.get("warm_start_run") == base
        assert refit.lambda1 == 0.2  # what the λ1 box shows for log10 λ1 = -0.7 (exact λ)
        assert panel.wait_shown(refit.id, RUN_TIMEOUT)
        assert ds.store.get_run(refit.id).status == "done"
        assert ds.dash._pinned[1] == refit.id
    finally:
        panel.refit_box.value = False
    # a server-side value change (not the user) never re-fits
    n_now = len(ds.store.list_runs())
    panel.refit_box.value = True
    panel.log_l1.value = -0.6
    time.sleep(0.6)
    panel.refit_box.value = False
    assert len(ds.store.list_runs()) == n_now


def test_cancel_running_and_queued_runs(live: Any) -> None:
    from app.ui.train.panel import TrainSettings

    ds, panel = live, panel_of(live)
    add_small_demo(ds, name="cancel me")
    slow = TrainSettings("slowtest", 1.0, 1e-6, {})
    first = panel.train(settings=slow)
    second = panel.train(settings=slow)  # runs queue
    assert first is not None and second is not None
    assert wait_for(lambda: ds.store.get_run(first).status == "running", RUN_TIMEOUT)
    assert ds.store.get_run(second).status == "queued"
    assert wait_for(lambda: panel.progress.value > 0 and "iteration" in panel.live_line.content, 20)
    assert not panel.cancel_button.disabled
    assert panel.cancel() == first  # what the Cancel button does: the running run
    assert wait_for(lambda: ds.store.get_run(first).status == "cancelled", 20)
    assert wait_for(lambda: ds.store.get_run(second).status == "running", 20)
    assert panel.cancel() == second
    assert wait_for(lambda: ds.store.get_run(second).status == "cancelled", 20)
    assert panel.wait_idle(10)
    assert wait_for(lambda: panel.cancel_button.disabled, 5)
    assert f"run #{second} cancelled" in panel.live_line.content
    assert panel.runs_html.content.count(">cancelled<") >= 2


def test_failed_run_and_sigkilled_worker_leave_a_live_server(live: Any) -> None:
    from app.ui.train.panel import TrainSettings

    ds, panel = live, panel_of(live)
    add_small_demo(ds, name="kill me")
    # an exception in the fit: failed with the reason, shown as a notification
    bad = panel.train(settings=TrainSettings("failtest", 1.0, 1e-6, {}))
    assert wait_for(lambda: ds.store.get_run(bad).status == "failed", RUN_TIMEOUT)
    assert panel.wait_idle(10)
    assert any(t == f"Run #{bad} failed" and "too short" in b for t, b, _ in ds.dash.messages)
    # a run whose spec the worker refuses at once (unknown option): failed, said so
    refused = panel.train(settings=TrainSettings("lsdp", 1.0, 1e-6, {"bogus_option": 1}))
    assert wait_for(lambda: ds.store.get_run(refused).status == "failed", RUN_TIMEOUT)
    assert panel.wait_idle(10)
    assert f"run #{refused} failed" in panel.live_line.content and "bogus_option" in panel.live_line.content
    assert panel.cancel_button.disabled
    # a worker killed with SIGKILL: failed run, new worker, the server keeps serving
    run_id = panel.train(settings=TrainSettings("slowtest", 1.0, 1e-6, {}))
    assert wait_for(lambda: ds.jobs.worker_pid(run_id) is not None, RUN_TIMEOUT)
    os.kill(ds.jobs.worker_pid(run_id), signal.SIGKILL)
    assert wait_for(lambda: ds.store.get_run(run_id).status == "failed", 30)
    run = ds.store.get_run(run_id)
    assert run.error and ("kill" in run.error.lower() or "signal" in run.error.lower()), run.error
    assert panel.wait_idle(10)
    assert any(t == f"Run #{run_id} failed" for t, _, _ in ds.dash.messages)
    with urllib.request.urlopen(ds.url, timeout=10) as resp:
        assert resp.status == 200
    # the next run completes on the restarted worker
    panel.method.value = "RidgeRBF (selected demonstration)"
    try:
        nxt = panel.train()
        assert nxt is not None and panel.wait_shown(nxt, RUN_TIMEOUT)
        assert ds.store.get_run(nxt).status == "done"
    finally:
        panel.method.value = "LSDP (selected demonstration)"


def test_safety_check_flags_exceeding_primitive_and_download_needs_confirmation(live: Any) -> None:
    from app.core import Primitive
    from app.ui.export.panel import ExportNeedsConfirmation, check_primitive, export_model

    ds, panel = live, panel_of(live)
    bad = exceeding_primitive(ds.robot)
    report = check_primitive(bad, ds.robot)
    assert not report.ok
    wrist = ds.robot.joint_names[-1]
    hit = [v for v in report.violations if v.joint == wrist and v.quantity == "acceleration"]
    assert hit and hit[0].value > hit[0].limit and 0.0 <= hit[0].time <= 1.0
    assert wrist in report.summary() and "above the limit" in report.summary()
    with pytest.raises(ExportNeedsConfirmation):
        export_model(bad, ds.robot)
    # uploaded like a user would, it is stored as a run and played
    n_runs = len(ds.store.list_runs())
    run_id = panel.safety.upload("fast.json", bad.to_json().encode(), None)
    assert run_id is not None and len(ds.store.list_runs()) == n_runs + 1
    assert ds.store.get_run(run_id).status == "done" and ds.store.primitive_for_run(run_id) == bad
    assert ds.dash._pinned is not None and ds.dash._pinned[1] == run_id
    shown = panel.safety.result_html.content
    assert "FAIL" in shown and wrist in shown and "acceleration" in shown
    # Download needs the explicit confirmation
    panel.safety.last_download = None
    assert panel.safety.request_download(None) == "confirm"
    assert panel.safety.last_download is None and panel.safety.pending_confirmation is not None
    assert panel.safety.confirm_download(None) == "sent"
    name, data = panel.safety.last_download
    assert Primitive.from_json(data) == bad
    # a primitive within the limits downloads at once
    ok = replace(bad, theta=bad.theta * 1e-3)
    assert check_primitive(ok, ds.robot).ok
    panel.safety.show(None, ok)
    assert "PASS" in panel.safety.result_html.content
    assert panel.safety.request_download(None) == "sent"


def test_bad_model_uploads_are_refused_with_the_field_named(live: Any) -> None:
    ds, panel = live, panel_of(live)
    good = exceeding_primitive(ds.robot)
    doc = json.loads(good.to_json())
    n_runs = len(ds.store.list_runs())
    no_theta = dict(doc)
    del no_theta["theta"]
    wrong_shape = dict(doc, theta=[[1.0, 2.0]])
    newer = dict(doc, schema_version=99)
    cases = {
        "empty.json": (b"", "empty"),
        "text.json": (b"hello", "text.json"),
        "binary.json": (b"\xff\xfe\x00", "UTF-8"),
        "no_theta.json": (json.dumps(no_theta).encode(), "theta"),
        "shape.json": (json.dumps(wrong_shape).encode(), "theta"),
        "newer.json": (json.dumps(newer).encode(), "schema_version"),
        "three_joints.json": (
            json.dumps(dict(doc, joint_names=["a", "b", "c"], centers=doc["centers"][:3],
                            widths=doc["widths"][:3], theta=[r[:3] for r in doc["theta"]],
                            intercepts=doc["intercepts"][:3])).encode(),
            "joint",
        ),
        "huge.json": (b" " * (panel.safety.max_bytes + 1), "limit"),
    }
    for name, (content, word) in cases.items():
        assert panel.safety.upload(name, content, None) is None, name
        title, body, color = ds.dash.messages[-1]
        assert title == "Model not loaded" and color == "red", (name, title)
        assert name in body and word.lower() in body.lower(), (name, body)
    assert len(ds.store.list_runs()) == n_runs


def test_runs_and_results_survive_a_restart(tmp_path: Path) -> None:
    path = tmp_path / "s.sqlite"
    with make_dashboard(path, attach=True) as ds:
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(RUN_TIMEOUT)
        demo_id = add_small_demo(ds)
        panel.method.value = "RidgeRBF (selected demonstration)"
        run_id = panel.train()
        assert run_id is not None and panel.wait_shown(run_id, RUN_TIMEOUT)
        prim = ds.store.primitive_for_run(run_id)
        up = panel.safety.upload("mine.json", exceeding_primitive(ds.robot).to_json().encode(), None)
        table_before = panel.runs_html.content
        panel.close()
    with make_dashboard(path, attach=True) as ds:
        panel = panel_of(ds)
        runs = {r.id: r for r in ds.store.list_runs()}
        assert runs[run_id].status == "done" and runs[up].status == "done"
        assert ds.store.primitive_for_run(run_id) == prim
        assert f"<td>{run_id}</td>" in panel.runs_html.content and f"<td>{up}</td>" in panel.runs_html.content
        assert panel.runs_html.content.count("<tr") == table_before.count("<tr")
        assert any(o.startswith(f"#{run_id} ") for o in panel.run_selector.options)
        assert panel.last_done_run == up  # the newest finished run is the warm-start source
        # the Ranking/Export tabs follow the playing demonstration's stored result
        ds.dash.select(ds.store.get_demonstration(demo_id).recording_id, demo_id)
        assert panel.wait_idle(10)
        assert panel.safety.run_id == run_id and panel.ranking.run_id == run_id
        # selecting the run in the selector shows it again
        panel.show_run(up)
        assert panel.safety.run_id == up
        label = next(o for o in panel.run_selector.options if o.startswith(f"#{run_id} "))
        panel.run_selector.value = label
        assert wait_for(lambda: panel.shown_run == run_id, 10)
        assert panel.wait_idle(10)
        assert ds.dash._pinned is not None and ds.dash._pinned[1] == run_id
        assert panel.safety.run_id == run_id
        panel.close()


def test_limit_check_maps_joints_by_name_not_position() -> None:
    """A primitive whose columns are the robot's joints in another order is checked
    against each joint's own limits (the CLI and the dashboard share Robot.limits_for)."""
    from app.core import Primitive
    from app.robots import get_robot
    from app.ui.export.panel import check_primitive

    robot = get_robot(load_meshes=False)
    n = robot.n_joints
    names = list(robot.joint_names)
    names[0], names[3] = names[3], names[0]  # column 0 is the elbow, column 3 the base
    q0 = np.asarray(robot.home, dtype=float).copy()
    q0[0], q0[3] = 3.0, 0.0  # 3.0 rad: inside the elbow's range, outside the base yaw's (±2.6)
    prim = Primitive(
        method="ridge", joint_names=tuple(names), t_start=0.0, t_end=1.0, lambda1=0.0, lambda2=1e-4,
        centers=np.full((n, 1), 0.5), widths=np.full((n, 1), 0.05), theta=np.zeros((1, n)),
        intercepts=q0.reshape(n, 1), coupling="joint", metrics={"n_parameters": n},
    )
    assert check_primitive(prim, robot).ok
    reordered, lim, by_name = robot.limits_for(names)
    assert by_name and reordered == tuple(names)
    assert lim["upper"][0] == robot.upper[3] and lim["lower"][3] == robot.lower[0]
    generic, lim2, by_name2 = robot.limits_for([f"q{i + 1}" for i in range(n)])
    assert not by_name2 and generic == tuple(robot.joint_names) and np.array_equal(lim2["upper"], robot.upper)
    with pytest.raises(ValueError, match="joint"):
        robot.limits_for(names[:3])


# ---------------------------------------------------------------- issue 24 #6–8: slider edges


def test_exact_lambda_boxes_take_values_beyond_the_slider_and_say_so(live: Any) -> None:
    """Issue 24 #8: "2.7e-6" (λ1), "50" (λ1) and "1e-12" (λ2) were clamped to the slider's ends."""
    from app.ui.train.settings import LOG_L1_RANGE, LOG_L2_RANGE

    panel = panel_of(live)
    panel.method.value = "LSDP (selected demonstration)"
    assert LOG_L1_RANGE[1] == 0.0          # issue 24 #6: the slider ends at λ1 = λ1_max (= 1)
    for key, text, value, end in (("l1", "2.7e-6", 2.7e-6, LOG_L1_RANGE[0]), ("l1", "50", 50.0, LOG_L1_RANGE[1]),
                                  ("l2", "1e-12", 1e-12, LOG_L2_RANGE[0]), ("l2", "0", 0.0, LOG_L2_RANGE[0])):
        panel.set_lambda(key, text)
        slider = panel.log_l1 if key == "l1" else panel.log_l2
        assert slider.value == end
        assert (panel.lambda1 if key == "l1" else panel.lambda2) == value
        assert (panel.settings().lambda1 if key == "l1" else panel.settings().lambda2) == value
        assert "beyond the slider's range" in panel.lambda_line.content
    assert "every feature is pruned" in panel.lambda_line.content   # λ1 = 50 ≥ λ1_max
    # moving the slider off the typed value gives the slider's value again
    panel.log_l1.value = -2.0
    panel._forget_moved_exact()
    panel.log_l1.value = LOG_L1_RANGE[1]
    assert panel.lambda1 == 1.0
    panel.set_lambda("l1", "0.01")
    panel.set_lambda("l2", "1e-6")
    assert "beyond" not in panel.lambda_line.content and "pruned" not in panel.lambda_line.content


def test_identical_train_requests_join_one_run(live: Any) -> None:
    """Issue 24 #7: two fast Train clicks (here from two threads at once) store one run."""
    from concurrent.futures import ThreadPoolExecutor

    ds, panel = live, panel_of(live)
    add_small_demo(ds, name="twins")
    fast_lsdp_settings(panel)
    panel.set_lambda("l1", "0.05")
    panel.set_lambda("l2", "1e-6")
    before = {r.id for r in ds.store.list_runs(history=False)}
    with ThreadPoolExecutor(2) as pool:
        ids = list(pool.map(lambda _: panel.train(), range(2)))
    again = panel.train()                  # a third press while it runs: joined too
    new = [r for r in ds.store.list_runs(history=False) if r.id not in before]
    assert len(new) == 1 and ids[0] == ids[1] == new[0].id
    assert again == new[0].id or ds.store.get_run(new[0].id).status == "done"
    assert panel.wait_shown(new[0].id, RUN_TIMEOUT)


def test_empty_fit_is_shown_and_a_slow_drag_stores_one_run(live: Any) -> None:
    """Issue 24 #6 and #7: λ1 at the slider's top gives a fit without features, said in the panel;
    re-fits warm-started from it work; a slow drag (pauses longer than the release time) stores
    one run, the last."""
    from app.ui.train.settings import LOG_L1_RANGE, RELEASE_DEBOUNCE_S

    ds, panel = live, panel_of(live)
    add_small_demo(ds, name="edges")
    fast_lsdp_settings(panel)
    panel.set_lambda("l2", "1e-6")
    panel.log_l1.value = LOG_L1_RANGE[1]
    empty = panel.train()
    assert empty is not None and panel.wait_shown(empty, RUN_TIMEOUT)
    assert ds.store.primitive_for_run(empty).n_features == 0
    assert wait_for(lambda: "no features" in panel.live_line.content, 10), panel.live_line.content
    assert panel.warm_base() == empty
    before = {r.id for r in ds.store.list_runs(history=False)}
    panel.refit_box.value = True
    try:
        for v in (-1.0, -1.3, -1.6):       # a slow drag: each pause is taken for a release
            panel.log_l1.value = v
            panel._forget_moved_exact()
            panel.lambda_changed(from_user=True)
            time.sleep(RELEASE_DEBOUNCE_S + 0.4)
        assert wait_for(lambda: panel.refit_run is not None
                        and ds.store.get_run(panel.refit_run).status == "done", RUN_TIMEOUT)
        last = panel.refit_run
        assert wait_for(lambda: not panel.superseded, RUN_TIMEOUT)
    finally:
        panel.refit_box.value = False
    new = [r for r in ds.store.list_runs(history=False) if r.id not in before]
    assert [r.id for r in new] == [last], [(r.id, r.status, r.lambda1) for r in new]
    assert new[0].lambda1 == pytest.approx(10 ** -1.6, rel=0.01)
    assert ds.store.primitive_for_run(last).n_features > 0    # warm-started from the empty run
