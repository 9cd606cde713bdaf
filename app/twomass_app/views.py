"""The small views around the Compare tab, each a Viewer taking the store.

- :class:`NoticeView`: what the last change could not take, and why nothing can be computed;
- :class:`PresetView`: the preset selector (a preset is a complete state);
- :class:`BusyView`: "Computing…" while a page's computation runs;
- :class:`PageLink`: the page's address follows the state; "Copy link";
- :class:`VariantsView`: the Variants table (computed only while it is open);
- :class:`ExportView`: downloads and the parameter-file import.
"""
from __future__ import annotations

import html
import math

import panel as pn
from bokeh.models import ColumnDataSource, CustomJS

import twomass as tm

from . import exports
from .compat import guard_client_changes, skip_server_debounce
from .compute import VARIANT_METRICS
from .controls import refusal
from .layout import TOUCH_CSS, WRAP_CSS, touch
from .state import FIELDS, QUERY_KEYS, same, to_query, value_text
from .tables import table_pane, variants_html

_NOTICE_CSS = """
.tm-notice { background: #fff3cd; border: 1px solid #e0c36c; color: #533f03; border-radius: 4px;
             padding: 6px 12px; font-size: 14px; }
.tm-notice p { margin: 2px 0; white-space: pre-wrap; overflow-wrap: anywhere; }
"""


class NoticeView(pn.viewable.Viewer):
    """The page's alert: the store's notices and error, HTML-escaped (never Markdown)."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        self.pane = pn.pane.HTML("", visible=False, sizing_mode="stretch_width",
                                 disable_math=True, stylesheets=[_NOTICE_CSS])
        store.param.watch(self._show, ["notices", "error", "results"])
        self._show()

    def html(self) -> str:
        """The notices and the error as the page's alert ('' when there is nothing to say)."""
        store = self.store
        parts = list(store.notices)
        if store.error:
            shown = "showing the last valid one" if store.results is not None else \
                "nothing to show yet"
            parts.append(f"Cannot compute this combination ({shown}): {store.error}")
        if not parts:
            return ""
        return ('<div class="tm-notice" role="alert">'
                + "".join(f"<p>{html.escape(p)}</p>" for p in parts) + "</div>")

    def _show(self, *events) -> None:
        text = self.html()
        with pn.io.hold():
            if self.pane.object != text:
                self.pane.object = text
            self.pane.visible = bool(text)

    def __panel__(self):
        return self.pane


def show_quietly(view, widget, value) -> None:
    """Show ``value`` in ``widget`` as the state's, not as a user's choice: ``view._showing``
    is True while the widget's watchers run (they return at once then)."""
    if widget.value != value:
        view._showing = True
        try:
            widget.value = value
        finally:
            view._showing = False


CUSTOM = "custom"
#: Every field's default (the paper's Fig. 13 setting).
DEFAULTS = {k: getattr(tm.Scenario(), k) for k in FIELDS}
#: Presets: complete states, each the defaults (the paper's Figs. 13-15) with a few changes.
PRESETS = {
    "Paper R0 = 0.2": dict(inertia_ratio=0.2),
    "Paper R0 = 1": dict(inertia_ratio=1.0),
    "Paper R0 = 2": dict(inertia_ratio=2.0),
    "Paper R0 = 5": dict(inertia_ratio=5.0),
    "Nominal (no error, backlash, limit)": dict(err_JM=0.0, err_JL=0.0, err_Ks=0.0, backlash=0.0,
                                                torque_limit=math.inf),
}


def preset_values(name: str) -> dict:
    """Every field of a preset (the defaults with the preset's changes)."""
    return {**DEFAULTS, **PRESETS[name]}


def matching_preset(values: dict) -> str:
    """The preset whose fields all equal ``values``, or ``"custom"``."""
    for name in PRESETS:
        if all(same(v, values[k]) for k, v in preset_values(name).items()):
            return name
    return CUSTOM


class PresetView(pn.viewable.Viewer):
    """The preset selector: choosing one applies all its fields; it shows the preset that
    the state matches ("custom" when none)."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        self.select = pn.widgets.Select(label="Preset", options=[CUSTOM] + list(PRESETS),
                                        value=matching_preset(store.fields()), width=220)
        guard_client_changes(skip_server_debounce(touch(self.select)),
                             lambda prop, raw: store.refuse(
                                 "Preset", refusal(prop, raw, "is not a preset")))
        self._showing = False
        #: the preset last chosen (or matched by the page's first state), None if none
        self.chosen = self.select.value if self.select.value in PRESETS else None
        self.select.param.watch(self._chosen, "value")
        store.state.param.watch(lambda *events: self._show(), list(FIELDS))

    def _chosen(self, event) -> None:
        if self._showing:
            return
        if event.new in PRESETS:
            self.chosen = event.new
            self.store.apply(preset_values(event.new), source=f"Preset {event.new!r}")
        elif event.new != CUSTOM:
            self.store.refuse("Preset", f"{value_text(event.new)} is not a preset")
        self._show()

    def _show(self) -> None:
        show_quietly(self, self.select, matching_preset(self.store.fields()))

    def __panel__(self):
        return self.select


class BusyView(pn.viewable.Viewer):
    """"Computing…" (role=status) while a computation of the page runs."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.pane = pn.pane.HTML("<span class='tm-busy' role='status'>Computing…</span>",
                                 visible=store.busy, margin=(12, 10))
        store.param.watch(lambda event: setattr(self.pane, "visible", event.new), "busy")

    def __panel__(self):
        return self.pane


#: Ctrl+Z / Ctrl+Shift+Z (or Ctrl+Y; ⌘ on a Mac) click the page's Undo / Redo buttons, unless
#: the focus is in a text box (it keeps its own undo). Installed once per page.
HISTORY_KEYS_JS = """
if (!window.__twomass_history_keys) {
  window.__twomass_history_keys = true;
  const find = (label) => {
    const stack = [document];
    while (stack.length) {
      const root = stack.pop();
      for (const el of root.querySelectorAll('*')) {
        if (el.tagName === 'BUTTON' && el.textContent.trim() === label) return el;
        if (el.shadowRoot) stack.push(el.shadowRoot);
      }
    }
    return null;
  };
  document.addEventListener('keydown', (ev) => {
    if (!(ev.ctrlKey || ev.metaKey) || ev.altKey) return;
    const k = (ev.key || '').toLowerCase();
    const label = k === 'z' ? (ev.shiftKey ? 'Redo' : 'Undo') : (k === 'y' ? 'Redo' : null);
    if (label === null) return;
    const t = ev.composedPath()[0];
    if (t && ((t.tagName === 'INPUT' && !['checkbox', 'radio', 'button'].includes(t.type))
              || t.tagName === 'TEXTAREA' || t.isContentEditable)) return;
    const button = find(label);
    ev.preventDefault();
    if (button && !button.disabled) button.click();
  });
}
"""


class HistoryView(pn.viewable.Viewer):
    """Undo, Redo (also Ctrl+Z, Ctrl+Shift+Z: :data:`HISTORY_KEYS_JS`), and Reset to the
    defaults or to the preset last chosen. Every click is checked on the server: one on a
    disabled button (no state to go back to) changes nothing."""

    def __init__(self, store, preset: PresetView, **params):
        super().__init__(**params)
        self.store, self.preset = store, preset
        b = {name: touch(pn.widgets.Button(label=name, width=width, margin=(22, 2, 5, 2)))
             for name, width in (("Undo", 58), ("Redo", 58), ("Reset to defaults", 128),
                                 ("Reset to preset", 118))}
        self.buttons = b
        for w in b.values():
            skip_server_debounce(w)
        b["Undo"].on_click(lambda event: store.undo())
        b["Redo"].on_click(lambda event: store.redo())
        b["Reset to defaults"].on_click(lambda event: store.reset(source="Reset to defaults"))
        b["Reset to preset"].on_click(lambda event: self._to_preset())
        store.param.watch(lambda *events: self._show(), ["can_undo", "can_redo"])
        store.state.param.watch(lambda *events: self._show(), list(FIELDS))
        self._show()

    def _to_preset(self) -> None:
        name = self.preset.chosen
        if name is None:                        # a click the disabled button should not send
            self.store.refuse("Reset to preset", "no preset was chosen: nothing was changed")
            return
        self.store.reset(preset_values(name), source=f"Reset to preset {name!r}")

    def _show(self) -> None:
        b, name = self.buttons, self.preset.chosen
        b["Undo"].disabled = not self.store.can_undo
        b["Redo"].disabled = not self.store.can_redo
        b["Reset to preset"].disabled = name is None
        b["Reset to preset"].description = (f"All fields as in {name!r}" if name else
                                            "Choose a preset first")

    def __panel__(self):
        return pn.Row(*self.buttons.values(), margin=0, stylesheets=[WRAP_CSS])


_COPY_CSS = """
.tm-copy { background: #0072b5; color: #fff; border: 1px solid #0072b5; border-radius: 4px;
           font: inherit; font-size: 14px; padding: 6px 16px; cursor: pointer; }
.tm-copy:hover { background: #005a8f; }
.tm-copy:focus-visible { outline: 2px solid #1a1a1a; outline-offset: 2px; }
""" + TOUCH_CSS
_COPY_JS = """
const url = window.location.href;
function fallback() { window.prompt('Copy this link:', url); }
if (navigator.clipboard && window.isSecureContext) {
  navigator.clipboard.writeText(url).then(() => {}, fallback);
} else { fallback(); }
"""
#: The page's address follows the state. After the next paint (replaceState costs a few ms), not
#: on an idle callback: requestIdleCallback without a timeout may never run on a busy page.
_URL_JS = """
const q = cb_obj.data.query[0];
requestAnimationFrame(() => setTimeout(() => {
  if (q !== undefined && q !== '' && ('?' + q) !== window.location.search) {
    window.history.replaceState(null, '', window.location.pathname + '?' + q + window.location.hash);
  }
}, 0));
"""


class PageLink(pn.viewable.Viewer):
    """The page's address holds the whole state (``state.to_query``) once the page is loaded;
    "Copy link" copies it.

    :attr:`source` (named ``url_state``) must be in the document: the dashboard carries it in
    the tags of its page mark (``Dashboard.mark``).
    """

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        self.loaded = False
        self.source = ColumnDataSource(name="url_state", data={"query": [""]})
        self.source.js_on_change("data", CustomJS(code=_URL_JS))
        # a plain button in the page, not a Panel Button with js_on_click: any Panel link makes
        # Panel walk the whole document for links on every later layout change (a tab opening)
        self.copy = pn.pane.HTML(
            f'<button type="button" class="tm-copy" onclick="{html.escape(_COPY_JS, quote=True)}">'
            "Copy link</button>", stylesheets=[_COPY_CSS], margin=(5, 10))
        store.state.param.watch(lambda *events: self.publish(), list(QUERY_KEYS))

    @property
    def query(self) -> str:
        """The full query string of the current state."""
        return to_query(self.store.state.values())

    def page_loaded(self) -> None:
        """Call once the browser has the document (``pn.state.onload``)."""
        self.loaded = True
        self.publish()

    def publish(self) -> None:
        if self.loaded:
            self.source.data = {"query": [self.query]}

    def __panel__(self):
        return self.copy


class VariantsView(pn.viewable.Viewer):
    """One row per variant of the current settings (fast, slow, plain PI); computed while the
    tab is open (``store.variants_open``)."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        self.table = table_pane(name="variants_table")
        store.param.watch(self._show, "variants")
        self._show()

    def _show(self, *events) -> None:
        table = self.store.variants
        if table is None:
            return
        if isinstance(table, ValueError):
            self.table.object = f"<p>Cannot compute the variants: {html.escape(str(table))}</p>"
        else:
            self.table.object = variants_html(table, VARIANT_METRICS)

    def __panel__(self):
        return pn.Column(pn.pane.Markdown(
            "Each row changes one thing of the current settings (left panel) and runs the "
            "nonlinear simulation for the fast observer, the slow observer, PI + notch and the "
            "plain PI (no observer). Yuki's H = √5 applies to the fast design only; I-P feeds the "
            "reference through the integrator only (no PI zero, less overshoot)."),
            self.table, sizing_mode="stretch_width")


class ExportView(pn.viewable.Viewer):
    """Downloads of the current state's data, and the parameter-file import."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store

    def import_values(self, values: dict, notices: list, filename: str | None = None):
        """Apply a parameter file (``exports.params_from_json``): notices name the file."""
        where = f"In the file {filename!r}" if filename else "In the parameter file"
        return self.store.apply(values, notices, source=where)

    def __panel__(self):
        return pn.Column(
            pn.pane.Markdown("Download the current state's time responses, parameters, gains or "
                             "a standalone HTML report (works offline). A parameter file can "
                             "be loaded again here; bad values are reported like in a link, "
                             "and a file that cannot be read changes nothing."),
            exports.export_buttons(lambda: self.store.state, self.store.results_of_state),
            pn.Row(pn.pane.Markdown("**Load parameters (JSON):**"),
                   exports.import_widget(self.import_values), stylesheets=[WRAP_CSS]),
            sizing_mode="stretch_width", name="export")


class UploadGuard:
    """A file too large to send is refused in the browser (``exports.UPLOAD_GUARD_JS``); what
    the browser reports of it arrives in :attr:`report` and becomes a notice.

    :attr:`report` (named ``upload_refused``) must be in the document: the dashboard carries
    it in the tags of its page mark (``Dashboard.mark``).
    """

    def __init__(self, store, doc=None):
        self.store = store
        self.report = ColumnDataSource(name="upload_refused",
                                       data={"name": [], "size": [], "accept": []})
        self.report.on_change("data", self._refused)
        if doc is not None:
            doc.js_on_event("document_ready", CustomJS(
                code=exports.UPLOAD_GUARD_JS,
                args={"report": self.report, "limits": exports.UPLOAD_LIMITS}))

    def _refused(self, attr, old, new) -> None:
        notice = exports.refused_upload(new)
        if notice is not None:
            self.store.say([notice])
