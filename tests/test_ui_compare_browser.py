"""The Compare tab in headless Chromium (issue 10): the side-by-side numbers of
up to four runs fit inside the panel, at 1400 px and in a narrower window, a
long set name included (it wraps; no column is pushed under the scroll bar);
the trade-off plot's log acceleration axis labels its decades, not every
minor tick."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.test_ui_review import ridge_runs
from tests.ui_helpers import chromium, make_dashboard, open_page, require_chromium, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.timeout(180)]

#: the side-by-side table, its cells, and the right edge viser's own widgets keep (the Ghosts buttons)
_FIT = """() => {
  const t = [...document.querySelectorAll('table')].find(x => [...x.querySelectorAll('td')]
              .some(c => c.textContent.trim() === 'param.'));
  const clear = [...document.querySelectorAll('button')].find(b => b.textContent.trim() === 'Clear');
  if (!t || !clear) return null;
  return {right: t.getBoundingClientRect().right, edge: clear.getBoundingClientRect().right,
          wide: t.scrollWidth - t.parentElement.clientWidth, columns: t.rows[0].cells.length,
          cut: [...t.querySelectorAll('td,th')].filter(c => c.scrollWidth > c.clientWidth + 0.5).length};
}"""


def test_side_by_side_numbers_fit_in_the_panel(tmp_path: Path) -> None:
    require_chromium()
    from app.core import RidgeRBF

    with make_dashboard(tmp_path / "s.sqlite", per_client=True) as ds:
        store = ds.store
        demo_id = store.list_demonstrations()[0].id
        runs = ridge_runs(ds, demo_id, [1e-6, 1.234e-3, 12.5])
        demo = store.get_demonstration(demo_id)
        est = RidgeRBF(n_features=8, lambda2=2.7e-6).fit(demo.t, demo.q, joint_names=demo.joint_names)
        with store.transaction():  # a run of a named set: its "data" cell is long, without spaces
            long = store.create_run("ridge", 0.0, 2.7e-6, [demo_id],
                                    {"n_features": 8, "set_name": "serves-from-the-lab-2026-12-15"})
            store.save_primitive(long, est.primitive_)
            store.update_run(long, status="done", progress=100.0)
        for width, height in ((1400, 900), (1024, 700)):
            with chromium(viewport=(width, height)) as ctx:
                page = open_page(ctx, ds.url)
                view = ds.app.wait_views(1)[0]
                view.select(view.selected_recording_id(), demo_id)
                page.get_by_role("tab", name="Compare").first.click()
                compare = view.panels["compare"]
                for ghosts in ([runs[0], long], [runs[0], long, *runs[1:]]):  # two runs, then four
                    view.set_ghosts(ghosts)
                    assert compare.wait_idle(30)
                    want = len(ghosts) + 1

                    def shown() -> dict | None:
                        fit = page.evaluate(_FIT)
                        return fit if fit is not None and fit["columns"] == want else None

                    assert wait_for(lambda: shown() is not None, 20), page.evaluate(_FIT)
                    fit = shown()
                    assert fit["right"] <= fit["edge"] + 1.0, (width, len(ghosts), fit)  # not under the scroll bar
                    assert fit["wide"] <= 0 and fit["cut"] == 0, (width, len(ghosts), fit)
                if width == 1400:
                    _decades_only(page, compare)


#: what the browser's uPlot drew on the trade-off plot's y axis (viser's testpoint of each chart)
_AXIS = """(uuid) => { const tp = ((window.__viserTestpoints || {}).uplots || {})[uuid];
  if (!tp || !tp.chart.axes[1]._values) return null;
  const a = tp.chart.axes[1]; return {values: a._values, min: tp.chart.scales.y.min, max: tp.chart.scales.y.max}; }"""


def _decades_only(page, compare) -> None:
    import math

    from app.ui.compare.tradeoff import frontier_cache

    assert frontier_cache(compare.ctx).wait_idle(60)
    assert wait_for(lambda: compare.tradeoff.frontier is not None, 30)
    compare.redraw()

    def drawn() -> dict | None:  # the plot handle is read each time: a late frontier update replaces it
        plot = compare.tradeoff.plot
        axis = page.evaluate(_AXIS, plot._impl.uuid)
        return axis if axis is not None and axis["values"] == list(plot.axes[1]["values"]) else None

    assert wait_for(lambda: drawn() is not None, 40), (page.evaluate(_AXIS, compare.tradeoff.plot._impl.uuid),
                                                       compare.tradeoff.plot.axes[1]["values"])
    axis = drawn()
    shown = [v for v in axis["values"] if v is not None]
    decades = round(math.log10(axis["max"] / axis["min"]))
    assert 2 <= len(shown) <= decades + 1 <= 40, axis  # one label a decade at most, not 9
    assert all(float(v) > 0 and abs(math.log10(float(v)) - round(math.log10(float(v)))) < 1e-9 for v in shown
               if decades > 2), axis
