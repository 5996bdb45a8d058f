"""Figures for the training panels (``make bench``; ``-s`` shows them).

- GUI callback latency while a cLSDP run trains in the worker: the
  server-side duration of the callbacks a user triggers (λ slider, Train of a
  queued run, Cancel, run selector, feature selector, method dropdown), and,
  with Chromium, the latency "key on the log10 λ1 slider in the page ->
  server callback ran" (target < 100 ms; a key event dispatched and
  time-stamped in the page, the server callback stamps the same clock). With Chromium's software WebGL
  (SwiftShader) the 3D scene's re-rendering occupies the page's main thread,
  so the figure is also given with the 3D canvas hidden;
- time from Train to ghost updated for LSDP on one demonstration (target
  < 1 s): the built-in 1-s demonstration (500 samples) at the panel's
  defaults, and a 100-sample one with a small start grid;
- a warm re-fit after a λ1 change (what "re-fit on release" submits;
  target < 0.5 s);
- Cancel -> run marked cancelled.

Every figure is printed with the machine's load average: the fits run in a
worker process that competes for the same cores as everything else.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.test_ui_training import add_small_demo, panel_of
from tests.ui_helpers import CHROMIUM, chromium, make_dashboard, open_page, row, wait_for

pytestmark = pytest.mark.timeout(900)


def _ms(xs: list[float]) -> str:
    a = 1e3 * np.asarray(xs, dtype=float)
    return (f"median {np.median(a):.1f} ms, p95 {np.percentile(a, 95):.1f} ms, "
            f"max {a.max():.1f} ms (n={a.size})")


def _load() -> str:
    try:
        return "load average %.2f %.2f %.2f on %d cores" % (*os.getloadavg(), os.cpu_count() or 0)
    except OSError:
        return "load average unknown"


def _timed(fn: Any, *args: Any, **kw: Any) -> float:
    t0 = time.perf_counter()
    fn(*args, **kw)
    return time.perf_counter() - t0


def _train_to_ghost(panel: Any, run_id: int) -> tuple[float, float]:
    """(Train -> ghost updated, worker fit seconds) of a finished run."""
    assert panel.wait_shown(run_id, 600), panel.store.get_run(run_id)
    tl = panel.timeline[run_id]
    fit = panel.store.get_run(run_id).timings.get("fit", float("nan"))
    return tl["ghost"] - tl["submitted"], float(fit)


_KEY_JS = """(uuid) => {
  const el = document.querySelector(`[id="${uuid}"] [role="slider"]`) ||
             document.querySelector(`[id="${uuid}"]`).parentElement.querySelector('[role="slider"]');
  const key = (window.__lsdpFlip = !window.__lsdpFlip) ? "ArrowRight" : "ArrowLeft";
  const t0 = Date.now();
  el.dispatchEvent(new KeyboardEvent("keydown", {key, code: key, bubbles: true}));
  return t0;
}"""


def _browser_latency(panel: Any, page: Any, keep_going: Any, n: int = 15) -> list[float]:
    """Seconds from a key event on the log10 λ1 slider in the page to the server's on_update.

    The key event is dispatched in the page and time-stamped there
    (``Date.now()``); the server callback stamps ``time.time()``: one clock,
    one machine, no Playwright round trip in the figure.
    """
    seen: list[float] = []
    cb = panel.log_l1.on_update(lambda _e: seen.append(time.time()))
    out: list[float] = []
    try:
        for _ in range(n):
            if not keep_going():
                break
            k = len(seen)
            t0 = page.evaluate(_KEY_JS, panel.log_l1._impl.uuid) / 1000.0
            if wait_for(lambda: len(seen) > k, 5, period=0.002):
                out.append(seen[k] - t0)
            time.sleep(0.2)
    finally:
        panel.log_l1.remove_update_callback(cb)
    return out


def _open_train_tab(ctx: Any, url: str) -> Any:
    page = open_page(ctx, url)
    page.get_by_role("tab", name="Train").first.click()
    row(page, "log10 λ1").locator('[role="slider"]').first.wait_for(timeout=10_000)
    return page


def test_train_to_ghost_and_warm_refit(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(300)
        print(f"\n[ui-train] {_load()}")
        # the built-in session's first demonstration (1 s, 500 samples), panel defaults
        panel.method.value = "LSDP (selected demonstration)"
        rid = panel.train()
        total, fit = _train_to_ghost(panel, rid)
        prim = ds.store.primitive_for_run(rid)
        print(f"[ui-train] Train -> ghost, LSDP, built-in demo (500 samples, λ1={panel.lambda1:.3g}, "
              f"λ2={panel.lambda2:.2g}, {int(panel.n_init.value)}-centre grid, "
              f"≤{int(panel.max_iter.value)} iterations): {total:.2f} s "
              f"(worker fit {fit:.2f} s, {prim.n_features} features)")
        # warm re-fit after a λ1 change, as "re-fit on release" submits it
        panel.log_l1.value = panel.log_l1.value + 0.1
        rid2 = panel.refit()
        assert ds.store.get_run(rid2).options.get("warm_start_run") == rid
        total2, fit2 = _train_to_ghost(panel, rid2)
        print(f"[ui-train] warm re-fit (λ1 × 1.26, from run {rid}), built-in demo: {total2:.2f} s "
              f"(worker fit {fit2:.2f} s)")
        # a short demonstration (100 samples) with a small start grid
        add_small_demo(ds, n=100)
        panel.n_init.value = 15
        rid3 = panel.train()
        total3, fit3 = _train_to_ghost(panel, rid3)
        print(f"[ui-train] Train -> ghost, LSDP, 100-sample demo, 15-centre grid: {total3:.2f} s "
              f"(worker fit {fit3:.2f} s)")
        panel.log_l1.value = panel.log_l1.value + 0.1
        rid4 = panel.refit()
        total4, fit4 = _train_to_ghost(panel, rid4)
        print(f"[ui-train] warm re-fit, 100-sample demo: {total4:.2f} s (worker fit {fit4:.2f} s)")
        # the UI's own share: result event -> ghost shown (store read + show_primitive)
        own = [panel.timeline[r]["ghost"] - panel.timeline[r]["done_event"] for r in (rid, rid2, rid3, rid4)]
        print(f"[ui-train] JobManager 'done' event -> ghost updated: {_ms(own)}")
        panel.close()


def test_callback_latency_while_clsdp_trains(tmp_path: Path) -> None:
    with make_dashboard(tmp_path / "s.sqlite", attach=True) as ds:
        panel = panel_of(ds)
        assert ds.jobs.wait_ready(300)
        # a run to select / rank while the cLSDP trains
        panel.method.value = "RidgeRBF (selected demonstration)"
        ridge = panel.train()
        assert panel.wait_shown(ridge, 300)
        if CHROMIUM.exists():
            with chromium() as ctx:
                page = _open_train_tab(ctx, ds.url)
                idle = _browser_latency(panel, page, lambda: True)
                print(f"\n[ui-train] browser: key on 'log10 λ1' slider -> server callback ran, "
                      f"no training: {_ms(idle)} ({_load()})")
        panel.method.value = "cLSDP (selected set)"
        ids = panel.demo_ids_for("clsdp")
        clsdp = panel.train()
        assert wait_for(lambda: ds.store.get_run(clsdp).status == "running", 120)
        time.sleep(1.0)
        print(f"\n[ui-train] cLSDP run {clsdp} on {len(ids)} demonstrations training; {_load()}")
        lat: dict[str, list[float]] = {k: [] for k in ("slider", "train+cancel queued", "run selector",
                                                        "feature", "method", "refresh runs")}
        for i in range(20):
            if ds.store.get_run(clsdp).status != "running":
                break
            panel.log_l1.value = -0.5 + 0.05 * (i % 4)
            lat["slider"].append(_timed(panel.lambda_changed, from_user=False))
            lat["train+cancel queued"].append(_timed(lambda: panel.cancel(panel.train())))
            lat["run selector"].append(_timed(panel.show_run, ridge))
            rk = panel.ranking
            feat = rk.rows[i % len(rk.rows)]["feature"] if rk.rows else None
            lat["feature"].append(_timed(rk.select_feature, feat))
            lat["method"].append(_timed(panel._update_data_line))
            lat["refresh runs"].append(_timed(panel.refresh_runs))
            time.sleep(0.1)
        for k, v in lat.items():
            if v:
                print(f"[ui-train] callback '{k}' while cLSDP trains: {_ms(v)}")
        allv = [x for v in lat.values() for x in v]
        print(f"[ui-train] all callbacks while cLSDP trains: {_ms(allv)} (target < 100 ms)")

        if CHROMIUM.exists():
            with chromium() as ctx:
                page = _open_train_tab(ctx, ds.url)
                training = lambda: ds.store.get_run(clsdp).status == "running"  # noqa: E731
                busy = _browser_latency(panel, page, training)
                if busy:
                    print(f"[ui-train] browser: key on 'log10 λ1' slider -> server callback ran, while "
                          f"cLSDP trains: {_ms(busy)} (target < 100 ms)")
                # the same with the software-rendered 3D canvas hidden: the GUI path alone
                page.evaluate("() => { for (const c of document.querySelectorAll('canvas')) "
                              "if (!c.closest('.uplot')) c.style.display = 'none'; }")
                time.sleep(0.5)
                bare = _browser_latency(panel, page, training)
                if bare:
                    print(f"[ui-train] browser, 3D canvas hidden: key on slider -> server callback, "
                          f"while cLSDP trains: {_ms(bare)}")
        else:
            print(f"[ui-train] browser round trip skipped: no Chromium at {CHROMIUM}")
        # Cancel: the cLSDP run stops and is marked cancelled
        if ds.store.get_run(clsdp).status == "running":
            t0 = time.perf_counter()
            panel.cancel(clsdp)
            assert wait_for(lambda: ds.store.get_run(clsdp).status == "cancelled", 30, period=0.005)
            print(f"[ui-train] Cancel -> cLSDP run marked cancelled: {1e3 * (time.perf_counter() - t0):.0f} ms")
        else:
            run = ds.store.get_run(clsdp)
            print(f"[ui-train] cLSDP run ended before the cancel figure ({run.status}, "
                  f"fit {run.timings.get('fit', float('nan')):.1f} s)")
        panel.close()
