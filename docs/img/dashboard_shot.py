"""Retake the README's screenshots ``docs/img/dashboard.png`` and ``docs/img/ranking.png`` in headless Chromium.

The built-in session on a fresh store, as a first start of ``lsdp serve``
has it: the Train panel's default LSDP run learned by the worker process,
then a DMP and a ridge baseline with their defaults; the three are shown as
ghosts at once (the Compare tab: legend, Table-1 numbers side by side, the
trade-off plot over the frontier), the playback paused mid-serve. The
"Software WebGL rendering detected" notice of the software renderer is
closed, as a user would close it. ``--tab ranking``: the Ranking tab of the
LSDP run instead (its path plot and the figure downloads).

    .venv/bin/python docs/img/dashboard_shot.py [--tab compare|ranking] [OUT.png]

(default ``docs/img/dashboard.png``, or ``docs/img/ranking.png``; needs /usr/bin/chromium).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _fit_run(ds, method: str, demo_id: int) -> int:
    """A finished run of ``method`` with its estimator's defaults on ``demo_id`` (fitted here)."""
    from app.core import DMP, RidgeRBF

    demo = ds.store.get_demonstration(demo_id)
    est = {"dmp": DMP, "ridge": RidgeRBF}[method]().fit(demo.t, demo.q)
    prim = est.primitive_
    with ds.store.transaction():
        rid = ds.store.create_run(method, prim.lambda1, prim.lambda2, [demo_id], {})
        ds.store.save_primitive(rid, prim)
        ds.store.update_run(rid, status="done", progress=100.0)
    return int(rid)


def main(out: Path, tab: str = "compare") -> int:
    sys.path.insert(0, str(REPO))
    from app.ui.live.panel import start_for
    from app.ui.server import train_builtin
    from tests.ui_helpers import chromium, make_dashboard, open_page, wait_for

    with tempfile.TemporaryDirectory() as tmp, \
            make_dashboard(Path(tmp) / "s.sqlite", per_client=True, attach=True) as ds, \
            chromium((1400, 1060)) as ctx:
        live = start_for(ds.app, argparse.Namespace(listen="none", zmq=None, watch=None))
        try:
            lsdp = train_builtin(ds.app)  # what a first start queues
            assert lsdp is not None, "no worker"
            assert wait_for(lambda: ds.store.get_run(lsdp).status == "done", 600), ds.store.get_run(lsdp)
            page = open_page(ctx, ds.url)
            view = ds.dash
            demo_id = view.current_demo_id()
            runs = [lsdp] if tab == "ranking" else [lsdp, _fit_run(ds, "dmp", demo_id), _fit_run(ds, "ridge", demo_id)]
            view.ctx.poll()
            toast = page.locator(".mantine-Notification-root", has_text="Software WebGL rendering detected")
            if toast.count():
                toast.first.locator("button").first.click()
                toast.first.wait_for(state="detached", timeout=10_000)
            if tab == "ranking":
                page.get_by_role("tab", name="Ranking").first.click()
                page.get_by_text("Path figure").first.wait_for(timeout=60_000)
            else:
                page.get_by_role("tab", name="Compare").first.click()
                view.set_ghosts(runs)
                for r in runs:
                    page.get_by_text(f"run #{r} ").first.wait_for(timeout=30_000)
                compare = view.panels["compare"]
                assert wait_for(lambda: compare.tradeoff.frontier is not None, 120)
            view.player.pause()
            view.player.seek(0.55)
            page.wait_for_timeout(3000)
            out.parent.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(out))
            print(f"screenshot: {out} (runs {runs})")
        finally:
            live.close()
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tab", choices=("compare", "ranking"), default="compare")
    p.add_argument("out", nargs="?", type=Path, default=None)
    args = p.parse_args()
    name = "ranking.png" if args.tab == "ranking" else "dashboard.png"
    sys.exit(main(args.out or REPO / "docs" / "img" / name, args.tab))
