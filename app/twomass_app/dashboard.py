"""The dashboard: one DashboardState, controls that ask for changes, views that follow it.

Every way in -- a link, a parameter file, a preset, a robustness-map cell, a widget event --
goes through :meth:`Dashboard.request` / :meth:`Dashboard.apply_values`: each value is checked
on the server (:func:`state.check_value`), the combination repaired against the current state
(:func:`state.repair`), and what could not be taken is named in a notice with its source. After
every change of a field :meth:`Dashboard.update` recomputes, and the figures, tables, controls,
preset selector and robustness map show the new state in one message (``pn.io.hold()``).
"""
from __future__ import annotations

import html
import logging
import math
import re
from functools import partial

import panel as pn
from bokeh.models import ColumnDataSource, CustomJS

import twomass as tm

from . import exports, theory
from .compat import guard_client_changes
from .compute import OBSERVERS, VARIANT_METRICS, compute_scenarios, scenarios, variants_of
from .controls import Controls, refusal, same
from .jobs import Latest
from .figures import GROUPS, ObserverFigures, RangeFitter, legend_html, shared_ranges
from .robustness_view import RobustnessView
from .state import (FIELDS, DashboardState, check_value, fit_work, parse_query, repair,
                    run_steps, to_query, value_text)
from .tables import gains_html, gains_rows, table_pane, variants_html

log = logging.getLogger("twomass.app")

CUSTOM = "custom"
#: Presets: complete states, each the defaults (the paper's Figs. 13-15) with a few changes.
PRESETS = {
    "Paper R0 = 0.2": dict(inertia_ratio=0.2),
    "Paper R0 = 1": dict(inertia_ratio=1.0),
    "Paper R0 = 2": dict(inertia_ratio=2.0),
    "Paper R0 = 5": dict(inertia_ratio=5.0),
    "Nominal (no error, backlash, limit)": dict(err_JM=0.0, err_JL=0.0, err_Ks=0.0, backlash=0.0,
                                                torque_limit=math.inf),
}
MAIN_TABS = ("Compare", "Robustness map", "Variants", "Theory", "Export / import")
SUB_TABS = ("Time responses", "Frequency responses", "Poles", "Coefficient diagram")
_DEFAULTS = {k: getattr(tm.Scenario(), k) for k in FIELDS}
#: Integration steps per simulation up to which a Compare update runs at once on the event loop
#: (the three runs then take a few ms); heavier ones run on a worker thread (:mod:`.jobs`).
LIGHT_STEPS = 20_000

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
_NOTICE_CSS = """
.tm-notice { background: #fff3cd; border: 1px solid #e0c36c; color: #533f03; border-radius: 4px;
             padding: 6px 12px; font-size: 14px; }
.tm-notice p { margin: 2px 0; white-space: pre-wrap; overflow-wrap: anywhere; }
"""


def preset_values(name: str) -> dict:
    """Every field of a preset (the defaults with the preset's changes)."""
    return {**_DEFAULTS, **PRESETS[name]}


def matching_preset(values: dict) -> str:
    """The preset whose fields all equal ``values``, or ``"custom"``."""
    for name in PRESETS:
        if all(same(v, values[k]) for k, v in preset_values(name).items()):
            return name
    return CUSTOM


def release_memory(session_context) -> None:
    """After a session ends: collect garbage and hand freed heap back to the OS (glibc)."""
    import ctypes
    import gc

    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


class Dashboard(pn.viewable.Viewer):
    """Side-by-side fast/slow observer comparison driven by a single DashboardState.

    Parameters
    ----------
    state : DashboardState, optional
    query : str or dict, optional
        A link's query (or Bokeh's ``session_args``), applied before the first computation.
    """

    def __init__(self, state: DashboardState | None = None, query=None, **params):
        super().__init__(**params)
        self.state = state or DashboardState()
        self.error = ""
        self.notices: list[str] = []
        ranges = shared_ranges()
        self.ranges = RangeFitter(ranges)
        self.figs = {o: ObserverFigures(o, ranges) for o in OBSERVERS}
        self.url_source = ColumnDataSource(name="url_state", data={"query": [""]})
        self.url_source.js_on_change("data", CustomJS(code=_URL_JS))
        # what the browser reports of a file too large to send (exports.UPLOAD_GUARD_JS)
        self.upload_report = ColumnDataSource(name="upload_refused", data={"name": [], "size": []})
        self.upload_report.on_change("data", self._on_upload_refused)
        # tags carry the sources into the document
        self.figs["fast"].speed.tags = [self.url_source, self.upload_report]
        self.notice = pn.pane.HTML("", visible=False, sizing_mode="stretch_width",
                                   disable_math=True, stylesheets=[_NOTICE_CSS])
        self.gains = {o: table_pane(name=f"gains_{o}") for o in OBSERVERS}
        self.copy = pn.widgets.Button(label="Copy link", color="primary", width=110)
        self.copy.js_on_click(code=_COPY_JS)
        self.controls = Controls(self.state, self.request, self.refuse)
        self.preset = pn.widgets.Select(label="Preset", options=[CUSTOM] + list(PRESETS),
                                        value=CUSTOM, width=260)
        guard_client_changes(self.preset, lambda prop, raw: self.refuse(
            "Preset", refusal(prop, raw, "is not a preset")))
        self.preset.param.watch(self._on_preset, "value")
        self._showing_preset = False
        self.tabs, self.group_box = {}, {}
        self.columns = {o: self._column(o) for o in OBSERVERS}
        self.tabs["fast"].jslink(self.tabs["slow"], active="active", bidirectional=True)
        self._page_loaded = False
        self._has_data = False
        self._results = None
        self._pending = {o: set() for o in OBSERVERS}   # groups not yet sent (hidden tabs)
        self._robustness = None
        self.variants_table = table_pane(name="variants_table")
        self.busy = pn.pane.HTML("<span class='tm-busy' role='status'>Computing…</span>",
                                 visible=False, margin=(12, 10))
        doc = pn.state.curdoc
        self.jobs = Latest(doc if doc is not None and doc.session_context else None)
        if self.jobs.doc is not None:
            pn.state.on_session_destroyed(lambda session_context: self.close())
            self.jobs.doc.js_on_event("document_ready", CustomJS(
                code=exports.UPLOAD_GUARD_JS,
                args={"report": self.upload_report, "limit": exports.MAX_JSON_BYTES}))
        self._computed = self._variants_for = None     # the fields of what is shown
        # the other top-level tabs are built when first opened (a small first document)
        self.tab_box = {name: pn.Column(sizing_mode="stretch_width") for name in MAIN_TABS[1:]}
        self.theory_box = self.tab_box["Theory"]
        views = [self._compare()] + [self.tab_box[name] for name in MAIN_TABS[1:]]
        self.main_tabs = self._guarded_tabs(pn.Tabs(*zip(MAIN_TABS, views),
                                                    sizing_mode="stretch_width"))
        self.main_tabs.param.watch(self._on_main_tab, "active")
        if query:
            self.load_query(query)
        self.state.param.watch(self._on_change, list(FIELDS))
        self.state.param.watch(self._on_view, ["view"])
        # the first data go with the page (its document is built from them; the step budget
        # bounds the work): a result handed back later would patch a page not yet attached
        self.update(at_once=True)

    # -- the one way in ----------------------------------------------------------------------
    def request(self, changes: dict, source: str) -> bool:
        """Ask for field changes from a control, a preset or a map cell.

        Each value is checked as a link's value is (:func:`state.check_value`), then the
        combination is repaired against the current state (:func:`state.repair`).

        Parameters
        ----------
        changes : dict
            Field (or ``view``) -> value, as the widget holds it (anything a client may send).
        source : str
            What asked, for the notice (a control's label, ``"Preset '...'"``).

        Returns
        -------
        bool
            True when every change was taken; else the state keeps the refused fields and a
            notice names them.
        """
        notices = []
        taken = {}
        for name, value in changes.items():
            try:
                taken[name] = check_value(name, value)
            except ValueError as exc:
                now = value_text(getattr(self.state, name))
                notices.append(f"{source}: {name} {exc}; kept {now}")
        return not self._apply(taken, source, notices)

    def refuse(self, source: str, message: str) -> None:
        """A notice for an event that cannot be asked for (e.g. on a disabled control)."""
        notices = [f"{source}: {message}"]
        self._log(notices)
        self._show(notices)

    def load_query(self, query) -> list[str]:
        """Apply a URL query field by field; returns (and shows) the notices."""
        return self.apply_values(*parse_query(query), source="In the link")

    def apply_values(self, values: dict, notices: list, source: str = "In the link") -> list[str]:
        """Apply values already parsed (a link, a file) with their notices.

        Parameters
        ----------
        values : dict
            Valid field values (``parse_query``, ``exports.params_from_json``); fields not
            given keep their current values.
        notices : list of str
            What the parser could not use.
        source : str
            Prefix of the notices (``"In the link"``, ``"In the file 'x.json'"``).

        Returns
        -------
        list of str
            Every notice, shown in the page.
        """
        return self._apply(values, source, [f"{source}: {n}" for n in notices])

    def _apply(self, values: dict, source: str, notices: list[str]) -> list[str]:
        """Set valid values (repaired against the current state) and show every notice.

        ``notices`` are the ones the caller already has; the cross-field refusals are added.
        Returns all of them.
        """
        current = {k: getattr(self.state, k) for k in FIELDS}
        given = {k: v for k, v in values.items() if k in FIELDS}
        repaired, refused = repair({**current, **given}, current)
        notices = list(notices) + [
            f"{source}: {k}={value_text(given[k])} refused: {why}; kept {value_text(current[k])}"
            for k, why in refused]
        try:
            repaired, reduced = fit_work(repaired)
        except ValueError as exc:
            repaired, reduced = current, [f"refused ({exc}); nothing changed"]
        notices += [f"{source}: {n}" for n in reduced]
        changed = {k: v for k, v in repaired.items() if not same(v, current[k])}
        if "view" in values and values["view"] != self.state.view:
            changed["view"] = values["view"]
        with pn.io.hold():
            if changed:
                self.state.param.update(**changed)
            self._log(notices)
            if changed or notices:      # a no-op (a value sent back to its widget) keeps them
                self._show(notices)
        return notices

    @staticmethod
    def _log(notices):
        for n in notices:
            log.info("notice: %s", re.sub(r"[^\x20-\x7e]", "?", n)[:300])

    # -- presets -----------------------------------------------------------------------------
    def _on_preset(self, event):
        if self._showing_preset:
            return
        name = event.new
        if name in PRESETS:
            self.request(preset_values(name), f"Preset {name!r}")
        elif name != CUSTOM:
            self.refuse("Preset", f"{value_text(name)} is not a preset")
        self._show_preset()

    def _show_preset(self):
        name = matching_preset({k: getattr(self.state, k) for k in FIELDS})
        if self.preset.value != name:
            self._showing_preset = True
            try:
                self.preset.value = name
            finally:
                self._showing_preset = False

    # -- layout ------------------------------------------------------------------------------
    def _column(self, o):
        self.group_box[o] = {g: pn.Column(sizing_mode="stretch_width") for g in GROUPS}
        self.tabs[o] = self._guarded_tabs(pn.Tabs(
            *[(name, self.group_box[o][g]) for name, g in zip(SUB_TABS, GROUPS)],
            sizing_mode="stretch_width"), f"Tabs of the {o} observer")
        self.tabs[o].param.watch(self._on_tab, "active")
        self._show_group(o, "time")
        return pn.Column(self.gains[o], self.tabs[o], sizing_mode="stretch_width")

    def _guarded_tabs(self, tabs, label="Tabs"):
        return guard_client_changes(tabs, lambda prop, raw: self.refuse(
            label, refusal(prop, raw, f"is not a tab (0 to {len(tabs) - 1})")))

    def _show_group(self, o, group):
        """Put a group's figures into its tab (built on first show: a small first document)."""
        box = self.group_box[o][group]
        if not box.objects:
            box.objects = [x for fig in self.figs[o].figures(group) for x in _with_legend(fig)]

    def _on_tab(self, event):
        """Both columns show the same tab; its data is sent now if it changed while hidden."""
        with pn.io.hold():
            for tabs in self.tabs.values():
                if tabs.active != event.new:    # (param.trigger fires even an equal value)
                    tabs.active = event.new
            self._push()

    def _push(self):
        """Send the groups that are on screen and not yet sent; time responses always go."""
        if self._results is None:
            return
        for o in OBSERVERS:
            shown = {"time"}
            if self.state.view in ("both", o):
                shown.add(GROUPS[self.tabs[o].active])
            groups = self._pending[o] & shown
            for g in groups:
                self._show_group(o, g)
            if groups:
                self.figs[o].update(self._results, groups)
                self._pending[o] -= groups

    def _compare(self):
        return pn.Row(self.columns["fast"], self.columns["slow"], sizing_mode="stretch_width")

    def _variants_view(self):
        return pn.Column(pn.pane.Markdown(
            "Each row changes one thing of the current settings (left panel) and runs the "
            "nonlinear simulation for the fast observer, the slow observer and the plain PI "
            "(no observer). Yuki's H = √5 applies to the fast design only; I-P feeds the "
            "reference through the integrator only (no PI zero, less overshoot)."),
            self.variants_table, sizing_mode="stretch_width")

    def _export_view(self):
        return pn.Column(
            pn.pane.Markdown("Download the current state's time responses, parameters, gains or "
                             "a standalone HTML report (works offline). A parameter file can "
                             "be loaded again here; bad values are reported like in a link, "
                             "and a file that cannot be read changes nothing."),
            exports.export_buttons(lambda: self.state,
                                   self._results_of_state),
            pn.Row(pn.pane.Markdown("**Load parameters (JSON):**"),
                   exports.import_widget(self.import_values)),
            sizing_mode="stretch_width")

    def _results_of_state(self):
        """The Results of the current state, or None (not computed yet, or no valid result)."""
        return None if self.error or self._computed != self._fields() else self._results

    def _on_upload_refused(self, attr, old, new):
        notice = exports.refused_upload(new)
        if notice is not None:
            self._log([notice])
            self._show([notice])

    def import_values(self, values: dict, notices: list, filename: str | None = None):
        """Apply a parameter file (``exports.params_from_json``): notices name the file."""
        where = f"In the file {filename!r}" if filename else "In the parameter file"
        return self.apply_values(values, notices, source=where)

    def _on_main_tab(self, event):
        self._refresh_main_tab()

    def _refresh_main_tab(self):
        """Bring the open top-level tab up to date (the others wait until they are opened)."""
        name = MAIN_TABS[self.main_tabs.active]
        if name == "Compare":
            return
        box = self.tab_box[name]
        if not box.objects:
            box.objects = [self._tab_builders[name]()]
        if name == "Variants":
            self._compute()

    @property
    def _tab_builders(self):
        return {"Robustness map": lambda: self.robustness, "Variants": self._variants_view,
                "Theory": theory.theory_panel, "Export / import": self._export_view}

    @property
    def robustness(self) -> RobustnessView:
        """The robustness-map view (built on first use)."""
        if self._robustness is None:
            self._robustness = RobustnessView(self.state, self._load_cell, self.refuse)
        return self._robustness

    def _load_cell(self, changes):
        """A clicked robustness-map cell: load it and show it in the Compare tab."""
        if self.request(changes, "Robustness-map cell"):
            self.main_tabs.active = 0

    def __panel__(self):
        header = pn.Row(pn.pane.Markdown("## twomass — fast vs slow disturbance observer",
                                         margin=(0, 10)),
                        self.controls.items["view"], self.preset, self.copy, self.busy,
                        sizing_mode="stretch_width")
        body = pn.Row(self.controls, self.main_tabs, sizing_mode="stretch_width")
        return pn.Column(header, self.notice, body, sizing_mode="stretch_width")

    # -- updates -----------------------------------------------------------------------------
    def _on_change(self, *events):
        self.update()

    def _on_view(self, *events):
        """Layout only: which observer columns are shown (their data is sent if it is due)."""
        with pn.io.hold():
            self._show_columns()
            self.controls.items["view"].show()
            self._push()
            self._publish_url()

    def _show_columns(self):
        for o in OBSERVERS:
            self.columns[o].visible = self.state.view in ("both", o)

    def _in_use(self) -> dict:
        """Values the designs use where the state leaves them to the design (r = p, H)."""
        try:
            s = self.state.scenario("fast")
        except ValueError:
            return {}
        return {"slow_r": s.design("slow").r, "fast_H": s.design("fast").H}

    def update(self, at_once: bool = False):
        """Show the current state: controls, preset and map marker now, its data once computed
        (``at_once``: in the caller, however heavy)."""
        with pn.io.hold():
            self._show_columns()
            self.controls.show(self._in_use())
            self._show_preset()
            if self._robustness is not None:
                self._robustness.follow_state()
            self._publish_url()
        self._compute(at_once)

    def _fields(self) -> dict:
        return {k: getattr(self.state, k) for k in FIELDS}

    def _compute(self, at_once: bool = False):
        """Compute what the page lacks for the current state: its Compare data, and the
        Variants table when that tab is open (:mod:`.jobs`: off the event loop in a server
        session, one computation at a time per page; light Compare updates run at once)."""
        key = self._fields()
        want_compare = key != self._computed
        want_variants = self._variants_open() and key != self._variants_for
        if not (want_compare or want_variants):
            return
        try:
            scen = scenarios(self.state)
        except ValueError as exc:      # a state that no path into it lets through
            self._show_results(key, exc)
            return
        if want_compare and not want_variants and (at_once or run_steps(key) <= LIGHT_STEPS):
            self._show_results(key, _attempt(compute_scenarios, scen))
            return

        def work():
            return {"compare": _attempt(compute_scenarios, scen) if want_compare else None,
                    "variants": _attempt(variants_of, scen) if want_variants else None}

        self.jobs.submit(work, partial(self._computed_now, key))
        self._show_busy()

    def _computed_now(self, key, out, error):
        """A computation's result, on the event loop: shown if it is still the current state."""
        self._show_busy()
        if error is not None:       # a defect, not an input: log it, say so, keep the data
            log.error("computation failed", exc_info=error)
            self._show([f"The computation failed ({type(error).__name__}); the page shows "
                        "the last result. Please report this with the link."])
            return
        if key != self._fields():    # the state moved on meanwhile: compute that one
            self._compute()
            return
        with pn.io.hold():
            if out["compare"] is not None:
                self._show_results(key, out["compare"])
            if out["variants"] is not None:
                self._show_variants(key, out["variants"])

    def _show_busy(self):
        busy = self.jobs.busy
        if self.busy.visible != busy:
            self.busy.visible = busy

    def _show_results(self, key, res):
        """Show a Compare result (Results) or the reason there is none (ValueError)."""
        self._computed = key
        with pn.io.hold():
            if isinstance(res, ValueError):   # invalid combination: keep the last data, say why
                self.error = str(res)
            else:
                self.error = ""
                self._has_data = True
                self._results = res
                for o in OBSERVERS:
                    self._pending[o] = set(GROUPS)
                self.ranges.fit(res)
                self._push()
                for o in OBSERVERS:
                    self.gains[o].object = gains_html(o, gains_rows(
                        res.gains[o], res.metrics[o], res.metrics["pi"], res.verdict[o],
                        res.notes[o]))
            self._render_notice()

    def _show_variants(self, key, table):
        self._variants_for = key
        if isinstance(table, ValueError):
            self.variants_table.object = (f"<p>Cannot compute the variants: "
                                          f"{html.escape(str(table))}</p>")
        else:
            self.variants_table.object = variants_html(table, VARIANT_METRICS)

    def _variants_open(self) -> bool:
        return MAIN_TABS[self.main_tabs.active] == "Variants"

    def close(self):
        """The page has closed: drop its waiting computations and its map."""
        self.jobs.close()
        if self._robustness is not None:
            self._robustness.close()

    def page_loaded(self):
        """Call once the browser has the document (pn.state.onload): the URL gets the full query."""
        self._page_loaded = True
        self._publish_url()

    @property
    def query(self) -> str:
        """The full query string of the current state."""
        return to_query(self.state.values())

    def _publish_url(self):
        if self._page_loaded:
            self.url_source.data = {"query": [self.query]}

    def _show(self, notices):
        self.notices = list(notices)
        self._render_notice()

    def _render_notice(self):
        parts = list(self.notices)
        if self.error:
            shown = "showing the last valid one" if self._has_data else "nothing to show yet"
            parts.append(f"Cannot compute this combination ({shown}): {self.error}")
        self.notice.object = ('<div class="tm-notice" role="alert">'
                              + "".join(f"<p>{html.escape(p)}</p>" for p in parts) + "</div>"
                              if parts else "")
        self.notice.visible = bool(parts)


def _attempt(fn, *args):
    """``fn(*args)``, or the ValueError it raised (an input the computation refuses)."""
    try:
        return fn(*args)
    except ValueError as exc:
        return exc


def _with_legend(fig):
    legend = legend_html(fig)
    if "<svg" not in legend:       # no named lines (the pole map keeps its Bokeh legend)
        return [fig]
    return [pn.pane.HTML(legend, margin=(0, 10, -6, 50)), fig]
