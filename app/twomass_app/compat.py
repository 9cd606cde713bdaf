"""Every use of a private Panel or BokehJS API, in one place, for the pinned versions.

Pinned in ``constraints.txt``: panel 1.9.4, bokeh 3.9.2. Each shim has a test
(``tests/test_app_compat.py``, and the browser test of the paint shim) that fails when the
private API it relies on changes, so that an upgrade shows here and nowhere else.

- :func:`skip_server_debounce` sets ``Syncable._debounce`` (Panel waits 50 ms before it
  handles a change from the browser; an update costs ~5 ms here, so the dashboard handles it
  at once: key press -> painted 134 -> 98 ms when measured);
- :func:`refuse_unknown_choices` wraps ``Widget._process_property_change`` of a Select or a
  radio group: a value from the browser that Panel cannot map to an option (a Select value
  not in its options, a radio index out of range) raised inside Panel and was logged as a
  traceback; it is now dropped, reported, and the browser gets the value in use back;
- :func:`quiet_refused_client_values` turns Bokeh's traceback for a client value that fails
  Bokeh's own property validation (a string for a slider's value) into one log line (it
  depends on the text of Bokeh's log record);
- :data:`PAINT_SHIMS_JS` patches BokehJS's ``InlineStyleSheet._update`` so that a rewrite of
  a ``<style>`` element that changes nothing is skipped.
"""
from __future__ import annotations

import logging
from typing import Callable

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


def refuse_unknown_choices(widget, on_refused: Callable[[object], None]):
    """Drop browser values of a choice widget that match none of its options, without raising.

    Parameters
    ----------
    widget : panel.widgets.Select or panel.widgets.RadioButtonGroup
    on_refused : callable
        Called with the raw value the browser sent (for a notice).

    Returns
    -------
    The widget.
    """
    original = widget._process_property_change

    def guarded(props):
        try:
            return original(props)
        except (ValueError, IndexError, KeyError, TypeError):
            raw = props.get("value", props.get("active"))
            on_refused(raw)
            _resend_value(widget)
            return {}

    widget._process_property_change = guarded
    return widget


def _resend_value(widget) -> None:
    """Send the widget's value to the browser again (after the event being handled)."""
    import panel as pn

    doc = pn.state.curdoc
    if doc is not None and doc.session_context is not None:
        doc.add_next_tick_callback(lambda: widget.param.trigger("value"))


class _RefusedClientValue(logging.Filter):
    """One line, no traceback, for a client value that Bokeh's property validation refused."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if (isinstance(exc, ValueError) and str(record.msg).startswith("error handling message")
                and "failed to validate" in str(exc)):
            record.msg, record.args = "refused a client value: %s", (str(exc)[:300],)
            record.exc_info, record.exc_text = None, None
            record.levelno, record.levelname = logging.WARNING, "WARNING"
        return True


def quiet_refused_client_values() -> None:
    """Install the filter on Bokeh's protocol handler log (once per process)."""
    logger = logging.getLogger("bokeh.server.protocol_handler")
    if not any(isinstance(f, _RefusedClientValue) for f in logger.filters):
        logger.addFilter(_RefusedClientValue())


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
