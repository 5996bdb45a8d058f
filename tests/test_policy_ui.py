"""The Generalise tab: a policy on a stored cLSDP run, queried live, kept as a run.

A real dashboard (viser server, SQLite store, the WAM); the cLSDP primitive is
built directly (random features, one θ column per demonstration) so the test
needs no fit in a worker. The last test drives the tab from headless Chromium.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from app.core import Primitive
from app.data.recording import Recording
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, wait_for


def _clsdp_run(ds: Any, d: int = 3) -> tuple[int, list[int]]:
    """d demonstrations from different starts and a finished cLSDP run on them (stored directly)."""
    robot = ds.robot
    n, N = robot.n_joints, 60
    t = np.linspace(0.0, 1.0, N)
    rng = np.random.default_rng(0)
    qs = [robot.home + 0.2 * (k - 1) + np.outer(np.sin(np.pi * t), np.linspace(0.3, -0.3, n)) for k in range(d)]
    q_all = np.vstack(qs)
    rec_id = ds.store.add_recording(Recording(t=np.arange(N * d) / 60.0, q=q_all, joint_names=tuple(robot.joint_names),
                                              sample_rate=60.0, name="starts"))
    demo_ids = [int(i) for i in ds.store.add_demonstrations(rec_id, [(k * N, (k + 1) * N) for k in range(d)])]
    p = 5
    prim = Primitive(method="clsdp", joint_names=tuple(robot.joint_names), t_start=0.0, t_end=float(N - 1) / 60.0,
                     lambda1=0.1, lambda2=1e-6, centers=rng.uniform(0, 1, (n, p)), widths=np.full((n, p), 0.04),
                     theta=rng.normal(scale=0.1, size=(p, d)), intercepts=np.stack([q[0] for q in qs], axis=1),
                     coupling="demo")
    with ds.store.transaction():
        run_id = int(ds.store.create_run("clsdp", 0.1, 1e-6, demo_ids, {}))
        ds.store.save_primitive(run_id, prim)
        ds.store.update_run(run_id, status="done", progress=100.0)
    ds.dash.select(rec_id, demo_ids[0])
    return run_id, demo_ids


def _panel(ds: Any) -> Any:
    from app.ui import generalise

    if not any(p.name == "generalise" for p in ds.app.ctx.panels):
        generalise.register(ds.app)
    return ds.dash.panels["generalise"]


def test_fit_query_and_keep(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite") as ds:
        run_id, demo_ids = _clsdp_run(ds)
        panel = _panel(ds)
        panel.refresh_runs()
        assert panel.run.value.startswith(f"#{run_id} ")
        with pytest.raises(ValueError, match="no job worker"):
            panel.train_selected()
        panel.estimator.value = "ridge"
        panel.fit_later().result(timeout=60)
        assert "**ridge** policy over the start posture" in panel.summary.content
        assert len(panel._sliders) == ds.robot.n_joints and panel._dots is not None
        lo, hi, mid = panel.state.ranges()
        target = mid + 0.1 * (hi - mid)
        q = panel.ask(target)
        np.testing.assert_allclose(q.primitive.evaluate([q.primitive.t_start])[0], target, atol=1e-9)
        assert ds.dash._pinned[0] is q.primitive  # the ghost shows it
        assert "Predictive std" in panel.info.content and panel.state.query_ms < 1e4
        assert wait_for(lambda: panel._spread is not None, 20) and panel.state.spread().shape == (8, 100, 3)
        kept = panel.keep_shown()
        run = ds.store.get_run(kept, history=False)
        assert run.status == "done" and run.options["source"] == "policy" and list(run.demo_ids) == demo_ids
        assert ds.store.primitive_for_run(kept) == q.primitive
        from app.policy import policy_from_json

        name = panel.download_policy()
        got = policy_from_json(dict(ds.dash.downloads)[name])
        np.testing.assert_allclose(got.query(target).primitive.theta, q.primitive.theta, atol=1e-12)
        # the racket condition: a draggable target and the demonstrations' positions as dots
        panel.condition.value = "Racket position at T"
        panel.time_s.value = 0.2
        panel.fit_later().result(timeout=60)
        assert panel._target is not None and panel._sliders == []
        assert panel.state.dots().shape == (3, 3)
        q = panel.ask(panel.state.dots().mean(axis=0))
        assert q.primitive.n_demos == 1
        # values typed per demonstration ('demo,c1' rows; ';' separates them)
        panel.condition.value = "Typed values per demonstration"
        panel.values.value = "demo,speed; 1,0.1; 2,0.2; 3,0.4"
        panel.fit_later().result(timeout=60)
        assert panel._target is None and panel.typed.visible
        assert panel.state.policy.condition.labels == ("speed",)
        panel.typed.value = "0.3"
        panel.ask_typed()
        np.testing.assert_array_equal(panel.state.query.context, [0.3])


def test_generalise_tab_in_the_browser(tmp_path: Path) -> None:
    require_chromium()
    with make_dashboard(tmp_path / "s.sqlite", per_client=True) as ds, chromium() as ctx:
        from app.ui import generalise

        generalise.register(ds.app)
        page = open_page(ctx, ds.url)
        run_id, _ = _clsdp_run(ds)
        panel = ds.dash.panels["generalise"]
        assert wait_for(lambda: panel.run.value.startswith(f"#{run_id} "), 10)
        page.get_by_role("tab", name="Generalise").first.click()
        page.get_by_role("button", name="Fit policy").first.click()
        page.get_by_text("policy over the start posture").first.wait_for(timeout=30_000)
        page.get_by_text("Predictive std").first.wait_for(timeout=10_000)
        assert panel.state.query is not None
