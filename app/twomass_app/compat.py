"""Every use of a private Panel or BokehJS API, in one place, for the pinned versions.

:data:`PINNED` holds the versions the shims are written and tested for (the same pins as
``constraints.txt``); :func:`check_versions` warns at import when the installed panel or bokeh
differs. Each shim has a test (``tests/test_app_compat.py``) that fails when the private API it
relies on changes, so that an upgrade shows here and nowhere else.

- :func:`skip_server_debounce` sets ``Syncable._debounce``: Panel waits 50 ms before it
  handles a change from the browser; the dashboard handles it at once (key-press latency:
  benchmarks/RESULTS.md);
- :func:`guard_client_changes` wraps ``Widget._process_property_change`` (and reads
  ``_rename``, to send refused properties back): a value from the browser that Panel cannot
  map (a Select value not in its options, a radio or tab index out of range, a 401-digit
  integer) raised inside Panel and was logged as a traceback, a property no browser sends
  (``disabled``, a slider's ``start``) was taken; both are now dropped, reported, and sent back;
- :func:`quiet_refused_client_values` turns Bokeh's traceback for a client value that fails
  Bokeh's own property validation (a string for a slider's value) into one log line (it
  depends on the text of Bokeh's log record);
- :data:`PAINT_SHIMS_JS` patches BokehJS's ``InlineStyleSheet._update`` so that a rewrite of
  a ``<style>`` element that changes nothing is skipped;
- :func:`drop_panels_collection` cancels the full garbage collection Panel schedules (under
  the task name :data:`PANEL_GC_TASK`) a few seconds after a session's document is destroyed:
  the app's own collector (``startup.Collector``) runs them, at most once per interval;
- :data:`KEYBOARD_JS` gives BokehJS's rendered DOM what a keyboard and a screen reader need,
  relying on its class names (``.bk-tab``, ``.bk-header``, ``.noUi-handle``,
  ``.bk-slider-title``, ``.noUi-target[disabled]``): tab headers become a tablist (roving
  ``tabindex``, ``role=tab``, ``aria-selected``; arrow keys, Home / End, Enter and Space
  switch; the header moves first in the DOM, so that it comes before the panels in the tab
  order, as on screen), a slider handle gets its title as ``aria-label``, a disabled
  slider's handle, the number boxes' spin buttons (the arrow keys do what they do) and the
  plots' canvases and toolbar buttons leave the tab order, a card's header button is named by
  its title and a checkbox by its text (Bokeh 3.9 draws it as a ``div`` beside the input,
  not a ``label``);
- :func:`quiet_close_after_a_lost_ping` wraps Bokeh's ``WSHandler.on_close`` (and reads
  ``ServerConnection._session``): the close of a connection that Bokeh's keep-alive ping has
  already let go was a traceback in the log;
- :func:`serialize_without_defaults` replaces Bokeh's ``HasProps.query_properties_with_values``
  for serialization (``include_defaults=False``) with one that does not compute the defaults
  it drops: the same JSON, a page's pull ~5× faster.
"""
from __future__ import annotations

import logging
import warnings
from importlib import metadata
from typing import Callable

#: The versions of panel and bokeh whose private API the shims below use (constraints.txt).
PINNED = {"panel": "1.9.4", "bokeh": "3.9.2"}


class VersionWarning(RuntimeWarning):
    """The installed panel or bokeh is not the version the shims were written for."""


def version_mismatches() -> dict[str, tuple[str, str]]:
    """``{package: (pinned, installed)}`` for each of :data:`PINNED` installed at another
    version ("not installed" if it is missing); empty when all match."""
    out = {}
    for name, pinned in PINNED.items():
        try:
            installed = metadata.version(name)
        except metadata.PackageNotFoundError:
            installed = "not installed"
        if installed != pinned:
            out[name] = (pinned, installed)
    return out


def check_versions() -> dict[str, tuple[str, str]]:
    """Warn (a :class:`VersionWarning` and a log line) when panel or bokeh is not the pinned
    version; returns :func:`version_mismatches`. Run at import."""
    bad = version_mismatches()
    if bad:
        found = ", ".join(f"{name} {installed} (pinned {pinned})"
                          for name, (pinned, installed) in bad.items())
        msg = (f"twomass_app.compat uses private panel/bokeh API of the pinned versions; "
               f"installed: {found}. Run tests/test_app_compat.py: a shim may no longer work.")
        logging.getLogger("twomass.app").warning(msg)
        warnings.warn(msg, VersionWarning, stacklevel=2)
    return bad


check_versions()

#: ms Panel waits before handling a widget change from the browser (Panel's default: 50).
SERVER_DEBOUNCE_MS = 0


def skip_server_debounce(widget, ms: int = SERVER_DEBOUNCE_MS):
    """Handle this widget's browser changes at once (Panel's private ``_debounce``).

    Changes that arrive while one is being handled are still merged by Panel.

    Parameters
    ----------
    widget : panel.widgets.Widget or panel.layout.Tabs
    ms : int
        The wait instead of Panel's 50 ms (``benchmarks/trivial_app.py`` takes it from its link).

    Returns
    -------
    The widget.
    """
    if not hasattr(widget, "_debounce"):
        raise AttributeError("panel.reactive.Syncable._debounce is gone: see twomass_app.compat")
    widget._debounce = int(ms)
    return widget


#: The widget properties a browser sends for the widgets of this app; a change of any other
#: (``disabled``, a slider's ``start``/``end``, ``options``...) comes from a tampered client.
CLIENT_PROPERTIES = frozenset({"value", "value_throttled", "active", "filename", "mime_type"})
#: The properties ``check`` sees (a widget's value as Panel mapped it).
_CHECKED = ("value", "value_throttled")
#: Errors Panel raises while it maps a client value it cannot take (an index out of range, a
#: Select value not in its options, a 401-digit integer, a file that is not base64).
_MAPPING_ERRORS = (ValueError, IndexError, KeyError, TypeError, OverflowError)


def _count(widget) -> int:
    """Options of a radio group, tabs of a Tabs (what an ``active`` index may point at)."""
    items = getattr(widget, "options", None)
    if items is None:
        items = getattr(widget, "objects", ())
    return len(items)


def _option_texts(widget):
    """What a browser sends for a Select's options: its labels for list options, the values
    as text for ``{label: value}`` options (Bokeh's options are then (value, label) pairs);
    None for other widgets."""
    labels = getattr(widget, "labels", None)
    if isinstance(labels, dict) and not labels and hasattr(widget, "options"):
        return []                        # (a Select without options: Panel gives {} here)
    if not isinstance(labels, list):
        return None
    options = widget.options
    return [str(v) for v in options.values()] if isinstance(options, dict) else labels


def _bad_change(widget, msg: dict):
    """(property, value) of the first client change this widget cannot take, else None."""
    for prop, value in msg.items():
        if prop not in CLIENT_PROPERTIES:
            return prop, value
        if isinstance(value, int) and not isinstance(value, bool):
            if abs(value) > 1e15:                  # no index or slider value is that big
                return prop, value
            if prop == "active" and not 0 <= value < _count(widget):   # -1: Python's last
                return prop, value
        if prop == "active" and isinstance(value, list) and not all(     # a toggle group's
                isinstance(i, int) and not isinstance(i, bool) and 0 <= i < _count(widget)
                for i in value):
            return prop, value
        sent = _option_texts(widget)
        if prop == "value" and sent is not None and value not in sent:
            return prop, value
    return None


def guard_client_changes(widget, on_refused: Callable[[str, object], None],
                         check: Callable[[object], object] | None = None):
    """Refuse, without raising, a browser change this widget cannot take; send it back.

    Wraps Panel's private ``Widget._process_property_change`` (or ``Tabs``'): a property no
    browser sends (:data:`CLIENT_PROPERTIES`), a negative or huge index, a Select value that is
    none of its labels, or a value Panel itself fails to map is dropped; ``on_refused(property,
    raw)`` is called (for a notice) and the server sends the widget's properties in use again.

    Parameters
    ----------
    widget : panel.widgets.Widget or panel.layout.Tabs
    on_refused : callable
    check : callable, optional
        ``check(value) -> value`` for the widget's ``value`` (and ``value_throttled``) as Panel
        mapped it: returns the value to take or raises ``ValueError`` to refuse it;
        ``on_refused(property, raw, reason)`` is then called with the error's text as a third
        argument. Return the value as it came: a changed value is sent back to the browser,
        where it can arrive after the next change and undo it.

    Returns
    -------
    The widget.
    """
    original = widget._process_property_change

    def guarded(msg):
        bad = _bad_change(widget, msg)
        if bad is None:
            try:
                mapped = original(msg)
            except _MAPPING_ERRORS:
                bad = next(iter(msg.items()))
            else:
                try:
                    return {k: check(v) if check is not None and k in _CHECKED else v
                            for k, v in mapped.items()}
                except ValueError as exc:    # the check's reason goes with the refusal
                    on_refused(*next(iter(msg.items())), str(exc))
                    _resend(widget, msg)
                    return {}
        on_refused(*bad)
        _resend(widget, msg)
        return {}

    widget._process_property_change = guarded
    return widget


def _resend(widget, msg: dict) -> None:
    """Send the widget's server-side values of the refused properties to the browser again
    (after the event being handled)."""
    import panel as pn

    to_param = {v: k for k, v in getattr(widget, "_rename", {}).items() if v}
    names = [n for n in (to_param.get(p, p) for p in msg) if n in widget.param]
    doc = pn.state.curdoc
    if names and doc is not None and doc.session_context is not None:
        doc.add_next_tick_callback(lambda: widget.param.trigger(*names))


def _client_fault(exc) -> bool:
    """An error Bokeh raises for what a client sent (not a defect of the app)."""
    from bokeh.core.serialization import DeserializationError

    return (isinstance(exc, DeserializationError)      # incl. an unknown model id or event
            or isinstance(exc, ValueError) and ("failed to validate" in str(exc)
                                                or " event only applies to " in str(exc)))


class _RefusedClientValue(logging.Filter):
    """One line, no traceback, for a client message that Bokeh's protocol handler refused."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if (str(record.msg).startswith("error handling message")
                and _client_fault(exc)):
            # the client gets an ERROR reply; a value of the wrong type, an event for a model
            # that has none (a click on a slider), an unknown model id or event name
            what = "value" if "failed to validate" in str(exc) else "message"
            record.msg = "refused a client %s: %s: %s"
            record.args = (what, type(exc).__name__, str(exc)[:300])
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
#: (setting ``ctx.font``) or computed-style read forces a full style recalculation, many per
#: update (what they cost: benchmarks/RESULTS.md). The shim skips rewrites that change nothing
#: (the same result by construction). Run once the document is ready
#: (``Document.js_on_event("document_ready", ...)``). If the internal is gone, a warning is
#: logged and nothing else changes.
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


#: Keyboard and screen-reader access to BokehJS's tabs and sliders (run on
#: ``document_ready``; kept up after a document change that can add, show, switch or disable
#: controls, when the page is next idle (within 1 s): not after new data or text).
KEYBOARD_JS = r"""
if (!window.__twomass_keyboard) {
  window.__twomass_keyboard = true;
  const roots = () => {
    const out = [document];
    (function walk(root) { for (const el of root.querySelectorAll('*')) {
      if (el.shadowRoot) { out.push(el.shadowRoot); walk(el.shadowRoot); } } })(document);
    return out;
  };
  const deep = n => n.nodeType === 3 ? n.textContent : n.nodeType !== 1 || n.tagName === 'STYLE'
    ? '' : [...(n.shadowRoot ? n.shadowRoot.childNodes : []), ...n.childNodes].map(deep).join(' ');
  const fix = () => {
    for (const root of roots()) {
      for (const header of root.querySelectorAll('.bk-header')) {
        const tabs = header.querySelectorAll('.bk-tab');
        if (!tabs.length) continue;
        // the header comes after the panels in the DOM (its place on screen is a grid area):
        // first in the DOM, it comes first in the tab order too
        const first = Array.from(header.parentNode.children).find(c => c.tagName === 'DIV');
        if (first !== header) header.parentNode.insertBefore(header, first);
        const list = tabs[0].parentElement;
        if (list.getAttribute('role') !== 'tablist') list.setAttribute('role', 'tablist');
        tabs.forEach(tab => {
          const on = tab.classList.contains('bk-active');
          if (tab.getAttribute('role') !== 'tab') tab.setAttribute('role', 'tab');
          if (tab.getAttribute('aria-selected') !== String(on)) tab.setAttribute('aria-selected', String(on));
          const ti = on ? '0' : '-1';
          if (tab.getAttribute('tabindex') !== ti) tab.setAttribute('tabindex', ti);
        });
      }
      // the plots' canvases and toolbar buttons are for a pointer: not tab stops
      for (const el of root.querySelectorAll('.bk-layer.bk-events, .bk-OnOffButton, ' +
                                             '.bk-ClickButton, .bk-tool-overflow')) {
        if (el.getAttribute('tabindex') !== '-1') el.setAttribute('tabindex', '-1');
      }
      // a checkbox's text is a sibling div, not a <label>: it names nothing without this
      for (const box of root.querySelectorAll('input[type=checkbox]')) {
        const text = box.parentNode.querySelector('.bk-label');
        const name = text ? text.textContent.trim() : '';
        if (name && box.getAttribute('aria-label') !== name) box.setAttribute('aria-label', name);
      }
      for (const spin of root.querySelectorAll('.bk-spin-btn')) {   // the arrow keys do this
        if (spin.getAttribute('tabindex') !== '-1') spin.setAttribute('tabindex', '-1');
      }
      for (const head of root.querySelectorAll('button.card-header')) {
        const name = deep(head).replace(/\s+/g, ' ').trim();
        if (name && head.getAttribute('aria-label') !== name) head.setAttribute('aria-label', name);
      }
      for (const handle of root.querySelectorAll('.noUi-handle')) {
        const group = handle.closest('.bk-input-group') || root;
        const title = group.querySelector('.bk-slider-title');
        const text = title ? title.textContent.replace(/\s+/g, ' ').trim() : '';
        const name = text.lastIndexOf(': ') >= 0 ? text.slice(0, text.lastIndexOf(': ')) : text;
        if (name && handle.getAttribute('aria-label') !== name) handle.setAttribute('aria-label', name);
        const off = !!handle.closest('.noUi-target[disabled]');
        const ti = off ? '-1' : '0';
        if (handle.getAttribute('tabindex') !== ti) handle.setAttribute('tabindex', ti);
        if (off) handle.setAttribute('aria-disabled', 'true'); else handle.removeAttribute('aria-disabled');
      }
    }
  };
  let pending = null;
  // when the page is idle (within 1 s), not in the middle of building or painting it
  const later = () => { if (pending === null) pending = requestIdleCallback(
    () => { pending = null; fix(); }, {timeout: 1000}); };
  later();
  // only changes that can add, show, switch or disable what it fixes (not new data or text:
  // a key press's updates would cost a walk of every shadow root each)
  const WATCH = new Set(['active', 'disabled', 'tabs', 'objects', 'children', 'visible',
                         'collapsed', 'title', 'labels', 'stylesheets', 'css_classes']);
  const matters = (ev) => ev.attr !== undefined ? WATCH.has(ev.attr)
    : ev.cols === undefined && ev.patches === undefined && ev.data === undefined
      && ev.column_source === undefined;
  for (const doc of Bokeh.documents) doc.on_change((ev) => { if (matters(ev)) later(); });
  document.addEventListener('keydown', (ev) => {
    const tab = ev.composedPath()[0];
    if (!(tab && tab.classList && tab.classList.contains('bk-tab'))) return;
    const tabs = Array.from(tab.parentElement.querySelectorAll('.bk-tab'));
    const i = tabs.indexOf(tab);
    let j = null;
    if (ev.key === 'ArrowRight') j = (i + 1) % tabs.length;
    else if (ev.key === 'ArrowLeft') j = (i - 1 + tabs.length) % tabs.length;
    else if (ev.key === 'Home') j = 0;
    else if (ev.key === 'End') j = tabs.length - 1;
    else if (ev.key === 'Enter' || ev.key === ' ') { ev.preventDefault(); tab.click(); return; }
    if (j === null) return;
    ev.preventDefault();
    tabs[j].click();
    tabs[j].setAttribute('tabindex', '0');
    tabs[j].focus();
    later();
  }, true);
}
"""


def client_change(widget, **props) -> None:
    """Handle ``props`` as Panel handles a change message from a browser.

    Calls Panel's private ``Syncable._process_events`` (which goes through
    ``_process_property_change``, so through :func:`guard_client_changes`): for tests and
    scripts that play a client without a websocket. ``props`` are Bokeh property names
    (``value``, ``active``).
    """
    widget._process_events(props)


#: The ``pn.state.schedule_task`` name of the full garbage collection Panel runs ~5 s after the
#: last of a burst of destroyed session documents (``panel.io.document._destroy_document``).
PANEL_GC_TASK = "gc.collect"


def drop_panels_collection() -> bool:
    """Cancel Panel's pending garbage collection after ended sessions, if one is pending.

    Call on the event loop's turn after a session's document was destroyed (Panel schedules
    the collection in ``Document.destroy``, after the session's ``on_session_destroyed``
    callbacks). Returns whether one was pending.
    """
    import panel as pn

    try:
        pn.state.cancel_task(PANEL_GC_TASK)
    except KeyError:
        return False
    return True


_STOCK_QUERY = None                  # Bokeh's HasProps.query_properties_with_values, once saved
_MUST_READ: dict[type, frozenset] = {}   # model class -> properties whose read has an effect


def _must_read(obj) -> frozenset:
    """Properties of ``type(obj)`` that Bokeh's query has to read even when it drops the value:
    an unstable default (a container or model made on first read, then kept and serialized) or
    no default at all (the read raises ``UnsetValueError``, or gives ``Undefined``)."""
    from bokeh.core.property.singletons import Undefined

    cls = type(obj)
    if cls not in _MUST_READ:
        overrides = cls._overridden_defaults()
        _MUST_READ[cls] = frozenset(
            key for key in obj.properties(_with_props=True)
            if obj.lookup(key).has_unstable_default(obj)
            or overrides.get(key, obj.lookup(key).property._default) is Undefined)
    return _MUST_READ[cls]


def _query_properties_with_values(self, query, *, include_defaults=True,
                                  include_undefined=False):
    """Bokeh's ``HasProps.query_properties_with_values`` without computing the defaults it
    drops: with ``include_defaults=False`` (every serialization) it reads every property and
    then keeps only those set, themed or with an unstable default; this reads those (and
    :func:`_must_read`) only. Same result, same side effects."""
    if include_defaults:
        return _STOCK_QUERY(self, query, include_defaults=True,
                            include_undefined=include_undefined)
    from bokeh.core.property.descriptors import UnsetValueError
    from bokeh.core.property.singletons import Undefined
    from bokeh.core.property.wrappers import PropertyValueContainer

    selected = set(self._property_values) | set(self._unstable_default_values)
    themed_values = self.themed_values()
    themed = set(themed_values) if themed_values is not None else set()
    selected |= themed
    must = _must_read(self)
    result = {}
    for key in self.properties(_with_props=True):
        if key not in selected and key not in must:
            continue                  # Bokeh would compute its default and drop it
        descriptor = self.lookup(key)
        if not query(descriptor):
            continue
        try:
            value = descriptor.get_value(self)
        except UnsetValueError:
            if not include_undefined:
                raise
            value = Undefined
        else:
            if key not in selected:
                continue
            if (key not in themed and isinstance(value, PropertyValueContainer)
                    and key in self._unstable_default_values):
                continue
        result[key] = value
    return result


def serialize_without_defaults() -> bool:
    """Make Bokeh's serialization skip the defaults it computes and drops (idempotent).

    Bokeh 3.9's ``HasProps.query_properties_with_values`` (``bokeh/core/has_props.py``) reads
    every property of a model, default or not, before it drops the unset ones ("TODO: this
    should happen before get_value()"): 20,545 default computations in five pulls of the
    dashboard's document, ~70 % of each pull (benchmarks/RESULTS.md). Returns whether the shim
    was put in now.
    """
    global _STOCK_QUERY
    from bokeh.core.has_props import HasProps

    if _STOCK_QUERY is not None:
        return False
    _STOCK_QUERY = HasProps.query_properties_with_values
    HasProps.query_properties_with_values = _query_properties_with_values
    return True


_STOCK_ON_CLOSE = None               # Bokeh's WSHandler.on_close, once saved


def quiet_close_after_a_lost_ping() -> bool:
    """Make Bokeh's websocket close handler pass over a connection already let go (idempotent).

    Bokeh 3.9's server pings every client on its keep-alive interval
    (``BokehTornado._keep_alive``, ``bokeh/server/tornado.py``); a ping on a socket that has
    just died raises ``WebSocketClosedError``, and the server lets the connection go
    (``client_lost``, which detaches its session). When Tornado then reports the close,
    ``WSHandler.on_close`` reads ``connection.session``, whose assert fails: "Uncaught
    exception GET /app/ws" and a traceback in the log for a page that merely closed. Such a
    close is now one log line; every other close goes through Bokeh's own handler. Returns
    whether the shim was put in now.
    """
    global _STOCK_ON_CLOSE
    from bokeh.server.views.ws import WSHandler

    if _STOCK_ON_CLOSE is not None:
        return False
    stock = _STOCK_ON_CLOSE = WSHandler.on_close

    def on_close(self) -> None:
        connection = self.connection
        if connection is not None and connection._session is None:
            logging.getLogger("bokeh.server.views.ws").info(
                "WebSocket connection closed: code=%s, reason=%r (already let go: a keep-alive "
                "ping found it closed)", self.close_code, self.close_reason)
            return
        stock(self)

    WSHandler.on_close = on_close
    return True
