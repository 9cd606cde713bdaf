"""The dashboard: one DashboardState, widgets bound to it, figures that follow it."""
from __future__ import annotations

import html
import logging
import math
import re

import panel as pn
from bokeh.models import ColumnDataSource, CustomJS

import twomass as tm

from . import exports, theory
from .compute import OBSERVERS, VARIANT_METRICS, compute, variants
from .robustness_view import RobustnessView
from .figures import GROUPS, ObserverFigures, RangeFitter, legend_html, shared_ranges
from .state import FIELDS, QUERY_KEYS, DashboardState, parse_query, to_query

log = logging.getLogger("twomass.app")

PRESETS = {
    "Paper R0 = 0.2": dict(inertia_ratio=0.2),
    "Paper R0 = 1": dict(inertia_ratio=1.0),
    "Paper R0 = 2": dict(inertia_ratio=2.0),
    "Paper R0 = 5": dict(inertia_ratio=5.0),
    "Nominal (no error, backlash, limit)": dict(err_JM=0.0, err_JL=0.0, err_Ks=0.0, backlash=0.0,
                                                torque_limit=math.inf),
}
#: ms Panel waits before handling a widget change from the browser (Panel's default: 50)
SERVER_DEBOUNCE_MS = 0
MAIN_TABS = ("Compare", "Robustness map", "Variants", "Theory", "Export / import")
_PAPER = {k: getattr(tm.Scenario(), k) for k in ("err_JM", "err_JL", "err_Ks", "backlash",
                                                  "torque_limit")}

_COPY_JS = """
const url = window.location.href;
function fallback() { window.prompt('Copy this link:', url); }
if (navigator.clipboard && window.isSecureContext) {
  navigator.clipboard.writeText(url).then(() => {}, fallback);
} else { fallback(); }
"""
_URL_JS = """
const q = cb_obj.data.query[0];
// replaceState costs a few ms: do it when the plots have been painted
(window.requestIdleCallback || setTimeout)(() => {
  if (q !== undefined && ('?' + q) !== window.location.search) {
    window.history.replaceState(null, '', window.location.pathname + '?' + q + window.location.hash);
  }
});
"""


def release_memory(session_context) -> None:
    """After a session ends: collect garbage and hand freed heap back to the OS (glibc)."""
    import ctypes
    import gc

    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        pass


def resolve(given: dict, current: dict) -> tuple[dict, list[str]]:
    """Combine the link's fields with the current ones so that the Scenario is valid.

    Parameters
    ----------
    given : dict
        Fields from the link (already valid one by one).
    current : dict
        The state's current field values (a valid combination).

    Returns
    -------
    values, notices : dict, list of str
        The fields of ``given`` that can be applied, and one notice per field of the
        link that conflicts with the others (cross-field checks) and was dropped.
    """
    given = {k: v for k, v in given.items() if k in FIELDS}
    notices = []
    while given:
        try:
            tm.Scenario(**{**current, **given})
            break
        except ValueError as exc:
            msg = str(exc)
            named = sorted((k for k in given if k in msg), key=msg.find)
            bad = named[0] if named else sorted(given)[0]
            notices.append(f"{bad}={given.pop(bad)!r} ignored: {msg}")
    return given, notices


class Dashboard(pn.viewable.Viewer):
    """Side-by-side fast/slow observer comparison driven by a single DashboardState."""

    def __init__(self, state: DashboardState | None = None, **params):
        super().__init__(**params)
        self.state = state or DashboardState()
        self.error = ""
        self.notices: list[str] = []
        ranges = shared_ranges()
        self.ranges = RangeFitter(ranges)
        self.figs = {o: ObserverFigures(o, ranges) for o in OBSERVERS}
        self.url_source = ColumnDataSource(name="url_state", data={"query": [""]})
        self.url_source.js_on_change("data", CustomJS(code=_URL_JS))
        self.figs["fast"].speed.tags = [self.url_source]   # carries the source into the document
        self.notice = pn.pane.Alert("", alert_type="warning", visible=False,
                                    sizing_mode="stretch_width")
        # gains as Bokeh tables fed by sources: new numbers never re-lay out the page
        self.gains_source = {o: ColumnDataSource(name=f"gains_{o}", data=_gains_data([]))
                             for o in OBSERVERS}
        self.gains = {o: _gains_table(self.gains_source[o], o) for o in OBSERVERS}
        self.copy = pn.widgets.Button(label="Copy link", color="primary", width=110)
        self.copy.js_on_click(code=_COPY_JS)
        self._widgets = self._make_widgets()
        self.tabs, self.group_box = {}, {}
        self.columns = {o: self._column(o) for o in OBSERVERS}
        self.tabs["fast"].jslink(self.tabs["slow"], active="active", bidirectional=True)
        self._page_loaded = False
        self._has_data = False
        self._results = None
        self._pending = {o: set() for o in OBSERVERS}   # groups not yet sent (hidden tabs)
        self._robustness = None
        self.variants_source = ColumnDataSource(name="variants", data=_variants_empty())
        self._variants_dirty = True
        # the other top-level tabs are built when first opened (a small first document)
        self.tab_box = {name: pn.Column(sizing_mode="stretch_width") for name in MAIN_TABS[1:]}
        self.theory_box = self.tab_box["Theory"]
        views = [self._compare()] + [self.tab_box[name] for name in MAIN_TABS[1:]]
        self.main_tabs = pn.Tabs(*zip(MAIN_TABS, views), sizing_mode="stretch_width")
        self.main_tabs.param.watch(self._on_main_tab, "active")
        self.state.param.watch(self._on_change, list(QUERY_KEYS))
        self.update()

    # -- widgets ---------------------------------------------------------
    def _bind(self, widget, name, to_state=None, to_widget=None):
        """Two-way link widget <-> state field; the state is the truth.

        ``to_state(widget value)`` gives the field value (None: leave the state alone);
        ``to_widget(field value)`` the widget value (None: leave the widget alone).
        Widget updates made while syncing from the state never write back.
        """
        to_state = to_state or _clean
        to_widget = to_widget or (lambda v: v)

        def changed(event):
            if not self._syncing:
                value = to_state(event.new)
                if value is not None:
                    self._set(name, value)
        # Panel waits 50 ms (Syncable._debounce) before it handles a browser change; an
        # update costs ~5 ms here, so handle it at once (measured: key press -> painted
        # 134 -> 98 ms). Changes that arrive while one is handled are still merged.
        widget._debounce = SERVER_DEBOUNCE_MS
        widget.param.watch(changed, "value")
        self._bindings.append((widget, name, to_widget))
        return widget

    def _make_widgets(self):
        s = self.state
        w = {}
        self._bindings = []
        self._syncing = False
        lo, hi = s.param.inertia_ratio.bounds
        self.r0_slider = self._bind(
            pn.widgets.FloatSlider(label="Inertia ratio R0 (log scale)", start=math.log10(lo),
                                   end=math.log10(hi), step=0.01, format=_log_formatter(),
                                   value=math.log10(s.inertia_ratio), width=290),
            "inertia_ratio", to_state=lambda v: _clamp(float(f"{10 ** v:.4g}"), lo, hi),
            to_widget=math.log10)
        w["view"] = self._bind(pn.widgets.RadioButtonGroup(options=list(s.param.view.objects),
                                                           value=s.view), "view",
                               to_state=lambda v: v)
        for name in ("err_JL", "err_JM", "err_Ks", "backlash", "ref_step", "disturbance_step",
                     "disturbance_time", "t_end", "fast_cutoff_ratio", "sample_time"):
            p = s.param[name]
            start, end = p.softbounds or p.bounds
            start = p.bounds[0] if start is None else start
            end = p.bounds[1] if end is None else end
            w[name] = self._bind(
                pn.widgets.FloatSlider(label=p.label, start=start, end=end, step=p.step or 0.01,
                                       value=_clamp(getattr(s, name), start, end),
                                       width=290),
                name, to_widget=lambda v, a=start, b=end: _clamp(v, a, b))
        finite = math.isfinite(s.torque_limit)
        self.limit_slider = self._bind(
            pn.widgets.FloatSlider(label="Torque limit ±", start=0.2, end=5.0, step=0.05,
                                   value=_clamp(s.torque_limit if finite else 1.2, 0.2, 5.0),
                                   disabled=not finite, width=290),
            "torque_limit", to_state=lambda v: None if self.limit_off.value else _clean(v),
            to_widget=lambda v: _clamp(v, 0.2, 5.0) if math.isfinite(v) else None)
        self.limit_off = self._bind(
            pn.widgets.Checkbox(label="no torque limit", value=not finite), "torque_limit",
            to_state=lambda off: math.inf if off else _clean(self.limit_slider.value),
            to_widget=math.isinf)
        self.r_slider = self._bind(
            pn.widgets.FloatSlider(label="slow observer r", start=0.1, end=20.0, step=0.05,
                                   value=_clamp(s.slow_r or 2.0, 0.1, 20.0),
                                   disabled=s.slow_r is None, width=290),
            "slow_r", to_state=lambda v: None if self.r_default.value else _clean(v),
            to_widget=lambda v: None if v is None else _clamp(v, 0.1, 20.0))
        self.r_default = self._bind(
            pn.widgets.Checkbox(label="slow r = p = 1 + R0 (eq. 38)", value=s.slow_r is None),
            "slow_r", to_state=lambda on: _PDEFAULT if on else _clean(self.r_slider.value),
            to_widget=lambda v: v is None)
        w["anti_windup"] = self._bind(pn.widgets.Checkbox(label="Anti-windup", value=s.anti_windup),
                                      "anti_windup", to_state=bool)
        w["reference_path"] = self._bind(
            pn.widgets.RadioButtonGroup(options={"PI": "pi", "I-P (no PI zero)": "ip"},
                                        value=s.reference_path), "reference_path",
            to_state=lambda v: v)
        for name in ("gamma1", "gamma2", "gamma3"):
            p = s.param[name]
            w[name] = self._bind(pn.widgets.FloatInput(label=p.label, value=getattr(s, name),
                                                       start=p.bounds[0], end=p.bounds[1],
                                                       step=0.05, width=90), name)
        self.H_slider = self._bind(
            pn.widgets.FloatSlider(label="fast design H", start=1.05, end=4.0, step=0.01,
                                   value=_clamp(s.fast_H or math.sqrt(5), 1.05, 4.0),
                                   disabled=s.fast_H is None, width=290),
            "fast_H", to_state=lambda v: None if self.H_auto.value else _clean(v),
            to_widget=lambda v: None if v is None else _clamp(v, 1.05, 4.0))
        self.H_auto = self._bind(
            pn.widgets.Checkbox(label="H from the indices (Hori: 0.8√5 = 1.789)",
                                value=s.fast_H is None), "fast_H",
            to_state=lambda on: _PDEFAULT if on else _clean(self.H_slider.value),
            to_widget=lambda v: v is None)
        for name in ("J_total", "K_s"):
            p = s.param[name]
            w[name] = self._bind(pn.widgets.FloatInput(label=p.label, value=getattr(s, name),
                                                       start=p.bounds[0], end=p.bounds[1],
                                                       width=120), name)
        self.preset = pn.widgets.Select(label="Preset", options=["—"] + list(PRESETS), width=260)
        self.preset.param.watch(self._apply_preset, "value")
        return w

    def _set(self, name, value):
        value = None if value is _PDEFAULT else value
        if getattr(self.state, name) != value:
            try:
                setattr(self.state, name, value)
            except ValueError as exc:
                self._show([str(exc)])

    def _apply_preset(self, event):
        if event.new in PRESETS:
            values = dict(_PAPER)
            values.update(PRESETS[event.new])
            self.state.param.update(**values)

    def _sync_widgets(self):
        """Show the state in every widget (values set from Python: URL, presets)."""
        s = self.state
        self._syncing = True
        try:
            for widget, name, to_widget in self._bindings:
                value = to_widget(getattr(s, name))
                if value is not None and not _same(widget.value, value):
                    widget.value = value
            self.limit_slider.disabled = math.isinf(s.torque_limit)
            self.r_slider.disabled = s.slow_r is None
            self.H_slider.disabled = s.fast_H is None
        finally:
            self._syncing = False

    # -- layout ----------------------------------------------------------
    def _column(self, o):
        names = ("Time responses", "Frequency responses", "Poles", "Coefficient diagram")
        self.group_box[o] = {g: pn.Column(sizing_mode="stretch_width") for g in GROUPS}
        self.tabs[o] = pn.Tabs(*[(name, self.group_box[o][g]) for name, g in zip(names, GROUPS)],
                               sizing_mode="stretch_width")
        self.tabs[o].param.watch(self._on_tab, "active")
        self._show_group(o, "time")
        return pn.Column(self.gains[o], self.tabs[o], sizing_mode="stretch_width")

    def _show_group(self, o, group):
        """Put a group's figures into its tab (built on first show: a small first document)."""
        box = self.group_box[o][group]
        if not box.objects:
            box.objects = [x for fig in self.figs[o].figures(group) for x in _with_legend(fig)]

    def _on_tab(self, event):
        """Both columns show the same tab; its data is sent now if it changed while hidden."""
        with pn.io.hold():
            for tabs in self.tabs.values():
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

    def controls(self):
        w = self._widgets
        return pn.Column(
            "### Plant and model error", self.r0_slider, w["err_JL"], w["err_JM"], w["err_Ks"],
            pn.Row(w["J_total"], w["K_s"]),
            "### Nonlinearities", w["backlash"], self.limit_off, self.limit_slider,
            "### Test signals", w["ref_step"], w["disturbance_step"], w["disturbance_time"],
            w["t_end"],
            "### Observers", w["fast_cutoff_ratio"], self.r_default, self.r_slider,
            w["anti_windup"], w["sample_time"],
            "### Design variants", pn.Row(w["gamma1"], w["gamma2"], w["gamma3"]),
            self.H_auto, self.H_slider, w["reference_path"],
            width=320)

    def _compare(self):
        return pn.Row(self.columns["fast"], self.columns["slow"], sizing_mode="stretch_width")

    def _variants_view(self):
        from bokeh.models import DataTable, TableColumn

        cols = [TableColumn(field="variant", title="variant", width=220)]
        for o in ("fast", "slow", "pi"):
            cols += [TableColumn(field=f"{o}_{m}", title=f"{o}: {m.replace('_time', '')}",
                                 width=80) for m in VARIANT_METRICS]
        table = DataTable(source=self.variants_source, columns=cols, index_position=None,
                          height=280, sizing_mode="stretch_width", sortable=False)
        return pn.Column(pn.pane.Markdown(
            "Each row changes one thing of the current settings (left panel) and runs the "
            "nonlinear simulation for the fast observer, the slow observer and the plain PI "
            "(no observer). Yuki's H = √5 applies to the fast design only; I-P feeds the "
            "reference through the integrator only (no PI zero, less overshoot)."),
            pn.pane.Bokeh(table, sizing_mode="stretch_width"), sizing_mode="stretch_width")

    def _export_view(self):
        return pn.Column(
            pn.pane.Markdown("Download the current state's time responses, parameters, gains or "
                             "a standalone HTML report (works offline). A parameter file can "
                             "be loaded again here; bad values are reported like in a link."),
            exports.export_buttons(lambda: self.state,
                                   lambda: None if self.error else self._results),
            pn.Row(pn.pane.Markdown("**Load parameters (JSON):**"),
                   exports.import_widget(self.apply_values)),
            sizing_mode="stretch_width")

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
            self._refresh_variants()
        elif name == "Robustness map":
            self.robustness.mark_point()

    @property
    def _tab_builders(self):
        return {"Robustness map": lambda: self.robustness, "Variants": self._variants_view,
                "Theory": theory.theory_panel, "Export / import": self._export_view}

    @property
    def robustness(self) -> RobustnessView:
        """The robustness-map view (built on first use)."""
        if self._robustness is None:
            self._robustness = RobustnessView(self.state, self._load_cell)
        return self._robustness

    def _refresh_variants(self):
        if self._variants_dirty and not self.error:
            try:
                self.variants_source.data = variants(self.state)
            except ValueError as exc:
                self._show([f"variants: {exc}"])
            self._variants_dirty = False

    def _load_cell(self, changes):
        """A clicked robustness-map cell: load it and show it in the Compare tab."""
        self.state.param.update(**changes)
        self.main_tabs.active = 0

    def __panel__(self):
        header = pn.Row(pn.pane.Markdown("## twomass — fast vs slow disturbance observer",
                                         margin=(0, 10)),
                        self._widgets["view"], self.preset, self.copy,
                        sizing_mode="stretch_width")
        body = pn.Row(self.controls(), self.main_tabs, sizing_mode="stretch_width")
        return pn.Column(header, self.notice, body, sizing_mode="stretch_width")

    # -- updates ---------------------------------------------------------
    def _on_change(self, *events):
        self.update()

    def update(self):
        """Recompute everything for the current state and push it in one message."""
        with pn.io.hold():
            self._sync_widgets()
            for o in OBSERVERS:
                self.columns[o].visible = self.state.view in ("both", o)
            try:
                res = compute(self.state)
            except ValueError as exc:   # invalid combination: keep the last data, say why
                self.error = str(exc)
            else:
                self.error = ""
                self._has_data = True
                self._results = res
                for o in OBSERVERS:
                    self._pending[o] = set(GROUPS)
                self.ranges.fit(res)
                self._push()
                for o in OBSERVERS:
                    self.gains_source[o].data = _gains_data(_gains_rows(
                        res.gains[o], res.metrics[o], res.metrics["pi"], res.verdict[o],
                        res.notes[o]))
            self._variants_dirty = True
            self._refresh_main_tab()
            self._publish_url()
            self._render_notice()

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
        parts = []
        if self.notices:
            parts.append("Ignored in the link: " + "; ".join(html.escape(n) for n in self.notices))
        if self.error:
            shown = "showing the last valid one" if self._has_data else "nothing to show yet"
            parts.append(f"Cannot compute this combination ({shown}): " + html.escape(self.error))
        self.notice.object = "<br>".join(parts)
        self.notice.visible = bool(parts)

    def load_query(self, query) -> list[str]:
        """Apply a URL query field by field; returns (and shows) the notices."""
        return self.apply_values(*parse_query(query))

    def apply_values(self, values: dict, notices: list) -> list[str]:
        """Apply parsed values (a link, an imported file) with their notices; returns all notices."""
        notices = list(notices)
        good, cross = resolve(values, {k: getattr(self.state, k) for k in FIELDS})
        changed = {k: v for k, v in good.items() if getattr(self.state, k) != v}
        if "view" in values:
            changed["view"] = values["view"]
        if changed:
            self.state.param.update(**changed)
        self._show(notices + cross)
        for n in notices + cross:
            log.info("query: %s", re.sub(r"[^\x20-\x7e]", "?", n))
        return notices + cross


_PDEFAULT = object()   # "r = p" chosen in the UI (None means "no value" to _bind)


def _clean(v):
    """Drop the float noise of slider steps (0.22999999999999998 -> 0.23)."""
    return float(f"{float(v):.12g}")


def _same(a, b):
    """Equal, or floats within the noise that _clean removes (no echo to the browser)."""
    if isinstance(a, float) and isinstance(b, float) and math.isfinite(a) and math.isfinite(b):
        return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
    return a == b


def _clamp(v, lo, hi):
    return min(max(v, lo), hi)


def _log_formatter():
    from bokeh.models import CustomJSTickFormatter

    return CustomJSTickFormatter(code="return Math.pow(10, tick).toPrecision(3)")


def _gains_rows(rows, metrics, pi_metrics, verdict, note="") -> list[tuple[str, str, str]]:
    """Gains rows plus the step-response metrics (PI baseline beside) and the verdict."""
    def m(d, k, fmt="{:.3g}"):
        v = d[k]
        return "∞" if isinstance(v, float) and math.isinf(v) else fmt.format(v)
    return list(rows) + [
        ("overshoot / settling", f"{m(metrics, 'overshoot', '{:.1%}')} / "
         f"{m(metrics, 'settling_time')} s", f"PI: {m(pi_metrics, 'overshoot', '{:.1%}')} / "
         f"{m(pi_metrics, 'settling_time')} s"),
        ("load dip / recovery", f"{m(metrics, 'dip')} / {m(metrics, 'recovery_time')} s",
         f"PI: {m(pi_metrics, 'dip')} / {m(pi_metrics, 'recovery_time')} s"),
        ("verdict", verdict.split(";")[0], verdict.split(";")[-1].strip())] + (
        [("note", note, "")] if note else [])


def _with_legend(fig):
    legend = legend_html(fig)
    if "<svg" not in legend:       # no named lines (the pole map keeps its Bokeh legend)
        return [fig]
    return [pn.pane.HTML(legend, margin=(0, 10, -6, 50)), fig]


def _variants_empty() -> dict:
    return {"variant": [], **{f"{o}_{m}": [] for o in ("fast", "slow", "pi")
                              for m in VARIANT_METRICS}}


def _gains_data(rows) -> dict:
    return {"quantity": [r[0] for r in rows], "value": [r[1] for r in rows],
            "where": [r[2] for r in rows]}


def _gains_table(source, o):
    from bokeh.models import DataTable, TableColumn

    title = "Fast observer (resonance ratio control)" if o == "fast" else "Slow observer"
    table = DataTable(source=source, columns=[
        TableColumn(field="quantity", title=title, width=150),
        TableColumn(field="value", title="value", width=170),
        TableColumn(field="where", title="paper / note", width=230)],
        index_position=None, height=370, sizing_mode="stretch_width", row_height=24,
        sortable=False, reorderable=False)
    return pn.pane.Bokeh(table, sizing_mode="stretch_width")
