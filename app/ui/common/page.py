"""What the dashboard adds to viser's page: a key guard and a compact tab strip.

viser runs no scripts or style sheets of its own choosing, but an
``add_html`` element is inserted as HTML: its ``<style>`` applies to the
page, and an ``<img onerror>`` runs a script once per page
(:func:`page_extras_html`, added by every view).

The key guard
    viser's camera moves while an arrow key (or W A S D Q E) is held, from a
    listener on ``document`` that ignores only text inputs. On any other
    focused control of the panel (a slider's thumb, or its track, which
    takes the focus on a click; a button, a tab) the keys stop at
    ``<body>``, before the camera sees them: a slider keeps its arrows and
    Home/End/PageUp/PageDown, and ↑/↓ no longer turn the camera. ←/→ are the
    playback step keys (the command palette's hotkeys listen on ``<html>``):
    they stop at ``<html>``, so they step and never also turn the camera.
    With the 3D view or nothing focused, ↑/↓ and W A S D Q E move the camera
    as viser intends.

The tab strip
    Eleven tabs (Recordings … Generalise) do not fit one row of the panel:
    squeezed into one, every label was cut to two or three letters. The
    style drops the tab icons and tightens the padding, so the teach-in tabs
    (Recordings … Tuning) keep one row at 1400 px, and the rest wraps onto a
    second row with every label whole; a label never shrinks to an ellipsis.
"""

from __future__ import annotations

import html

#: Runs once per page (see the module docstring).
KEY_GUARD_JS = """
if (!window.__lsdpKeys) {
  window.__lsdpKeys = 1;
  var camKeys = /^(Arrow(Up|Down|Left|Right)|Key[WASDQE])$/;
  var inView = function (t) {
    var c = document.querySelector('canvas[data-engine]');
    return !t || !t.closest || t === document.body || t === document.documentElement || (c && t.contains(c));
  };
  document.body.addEventListener('keydown', function (e) {
    var t = e.target;
    if (inView(t)) { return; }
    if (t.closest('.mantine-Slider-root,[role=slider]') && /^(Arrow|Home|End|Page)/.test(e.key)) {
      e.stopPropagation();
    } else if (camKeys.test(e.code) && e.key !== 'ArrowLeft' && e.key !== 'ArrowRight') {
      e.stopPropagation();
    }
  });
  document.documentElement.addEventListener('keydown', function (e) {
    if (e.key === 'ArrowLeft' || e.key === 'ArrowRight') { e.stopPropagation(); }
  });
}
"""

#: Whole tab labels, wrapping onto a second row (see the module docstring).
TAB_STRIP_CSS = (
    "[data-dock-strip]{flex-wrap:wrap!important;row-gap:0.15em}"
    "[data-dock-strip]>[data-dock-tab]{padding:0 0.36em!important;flex:0 0 auto}"
    "[data-dock-strip]>[data-dock-tab]>div:first-child{display:none!important}"
    "[data-dock-strip]>[data-dock-tab]>span{font-size:0.9em}"
)


def page_extras_html() -> str:
    """The ``add_html`` content: the tab-strip style and the key guard."""
    script = " ".join(line.strip() for line in KEY_GUARD_JS.strip().splitlines())
    return (f"<style>{TAB_STRIP_CSS}</style>"
            f"<img alt='' src='data:,' style='display:none' onerror=\"{html.escape(script, quote=True)}\">")
