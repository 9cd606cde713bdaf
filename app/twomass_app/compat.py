"""Every use of a private Panel or BokehJS API, in one place, for the pinned versions.

Pinned in ``constraints.txt``: panel 1.9.4, bokeh 3.9.2. Each shim has a test
(``tests/test_app_compat.py``, and the browser test of the paint shim) that fails when the
private API it relies on changes, so that an upgrade shows here and nowhere else.

- :func:`skip_server_debounce` sets ``Syncable._debounce`` (Panel waits 50 ms before it
  handles a change from the browser; an update costs ~5 ms here, so the dashboard handles it
  at once: key press -> painted 134 -> 98 ms when measured);
- :data:`PAINT_SHIMS_JS` patches BokehJS's ``InlineStyleSheet._update`` so that a rewrite of
  a ``<style>`` element that changes nothing is skipped.
"""
from __future__ import annotations

#: ms Panel waits before handling a widget change from the browser (Panel's default: 50).
SERVER_DEBOUNCE_MS = 0


def skip_server_debounce(widget):
    """Handle this widget's browser changes at once (Panel's private ``_debounce``).

    Changes that arrive while one is being handled are still merged by Panel.

    Parameters
    ----------
    widget : panel.widgets.Widget

    Returns
    -------
    The widget.
    """
    if not hasattr(widget, "_debounce"):
        raise AttributeError("panel.reactive.Syncable._debounce is gone: see twomass_app.compat")
    widget._debounce = SERVER_DEBOUNCE_MS
    return widget


#: On every paint each BokehJS renderer (line, axis, grid, title, span, ...) rewrites the
#: ``<style>`` element that positions its DOM node (``InlineStyleSheet._update``), even when
#: the text is the same; each rewrite invalidates the page's style, and the next text drawn
#: (setting ``ctx.font``) or computed-style read forces a full style recalculation: ~24 of them
#: per update, 20-30 ms. The shim skips rewrites that change nothing (the same result by
#: construction). Run once the document is ready (``Document.js_on_event("document_ready",
#: ...)``). If the internal is gone, a warning is logged and nothing else changes.
PAINT_SHIMS_JS = """
try {
  const sheet = Bokeh.require("core/dom").InlineStyleSheet.prototype;
  const update = sheet._update;
  sheet._update = function (css) {
    if (this.el.textContent !== css) { update.call(this, css); }
  };
} catch (e) {
  console.warn("twomass: BokehJS paint shim not applied", e);
}
"""
