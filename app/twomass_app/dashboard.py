"""The dashboard: one DashboardState, widgets bound to it, figures that follow it."""
from __future__ import annotations

import html
import logging
import math
import re

import panel as pn
import param
from bokeh.models import ColumnDataSource, CustomJS

import twomass as tm

from .compute import OBSERVERS, compute
from .figures import ObserverFigures, shared_ranges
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
if (q !== undefined && ('?' + q) !== window.location.search) {
  window.history.replaceState(null, '', window.location.pathname + '?' + q + window.location.hash);
}
"""


def resolve(values: dict) -> tuple[dict, list[str]]:
    """Drop fields that make the combination invalid (cross-field checks), one at a time."""
    notices = []
    values = dict(values)
    for _ in range(len(FIELDS)):
        try:
            tm.Scenario(**{k: v for k, v in values.items() if k in FIELDS})
            return values, notices
        except ValueError as exc:
            msg = str(exc)
            bad = next((k for k in sorted(values, key=lambda k: msg.find(k) if k in msg else 1e9)
                        if k in msg and k in FIELDS), None)
            if bad is None:
                break
            notices.append(f"{bad}={values.pop(bad)!r} ignored: {msg}")
    return {k: v for k, v in values.items() if k not in FIELDS}, notices + ["fields reset"]


class Dashboard(pn.viewable.Viewer):
    """Side-by-side fast/slow observer comparison driven by a single DashboardState."""

    def __init__(self, state: DashboardState | None = None, **params):
        super().__init__(**params)
        self.state = state or DashboardState()
        self.error = ""
        self.notices: list[str] = []
        ranges = shared_ranges()
        self.figs = {o: ObserverFigures(o, ranges) for o in OBSERVERS}
        self.url_source = ColumnDataSource(name="url_state", data={"query": [""]})
        self.url_source.js_on_change("data", CustomJS(code=_URL_JS))
        self.figs["fast"].speed.tags = [self.url_source]   # carries the source into the document
        self.notice = pn.pane.Alert("", alert_type="warning", visible=False,
                                    sizing_mode="stretch_width")
        self.gains = {o: pn.pane.HTML("", height=360, sizing_mode="stretch_width")
                      for o in OBSERVERS}   # fixed height: new text never re-lays out the page
        self.copy = pn.widgets.Button(name="Copy link", button_type="primary", width=110)
        self.copy.js_on_click(code=_COPY_JS)
        self._widgets = self._make_widgets()
        self.columns = {o: self._column(o) for o in OBSERVERS}
        self._page_loaded = False
        self.state.param.watch(self._on_change, list(QUERY_KEYS))
        self.update()

    # -- widgets ---------------------------------------------------------
    def _make_widgets(self):
        s = self.state
        w = {}
        lo, hi = (math.log10(b) for b in s.param.inertia_ratio.bounds)
        self.r0_slider = pn.widgets.FloatSlider(
            name="Inertia ratio R0 (log scale)", start=lo, end=hi, step=0.01,
            value=math.log10(s.inertia_ratio),
            format=_log_formatter(), sizing_mode="stretch_width")
        self.r0_slider.param.watch(lambda e: self._set("inertia_ratio", round(10 ** e.new, 6)),
                                   "value")
        w["view"] = pn.widgets.RadioButtonGroup.from_param(s.param.view, button_type="default")
        for name in ("err_JL", "err_JM", "err_Ks", "backlash", "ref_step", "disturbance_step",
                     "disturbance_time", "t_end", "fast_cutoff_ratio", "sample_time"):
            w[name] = pn.widgets.FloatSlider.from_param(s.param[name], sizing_mode="stretch_width")
        self.limit_off = pn.widgets.Checkbox(name="no torque limit",
                                             value=math.isinf(s.torque_limit))
        self.limit_slider = pn.widgets.FloatSlider(
            name="Torque limit ±", start=0.2, end=5.0, step=0.05,
            value=s.torque_limit if math.isfinite(s.torque_limit) else 1.2,
            disabled=math.isinf(s.torque_limit), sizing_mode="stretch_width")
        self.limit_off.param.watch(lambda e: self._sync_limit(), "value")
        self.limit_slider.param.watch(lambda e: self._sync_limit(), "value")
        self.r_default = pn.widgets.Checkbox(name="slow r = p = 1 + R0 (eq. 38)",
                                             value=s.slow_r is None)
        self.r_slider = pn.widgets.FloatSlider(name="slow observer r", start=0.1, end=20.0,
                                               step=0.05, value=s.slow_r or 2.0,
                                               disabled=s.slow_r is None,
                                               sizing_mode="stretch_width")
        self.r_default.param.watch(lambda e: self._sync_r(), "value")
        self.r_slider.param.watch(lambda e: self._sync_r(), "value")
        w["anti_windup"] = pn.widgets.Checkbox.from_param(s.param.anti_windup)
        w["J_total"] = pn.widgets.FloatInput.from_param(s.param.J_total, width=120)
        w["K_s"] = pn.widgets.FloatInput.from_param(s.param.K_s, width=120)
        self.preset = pn.widgets.Select(name="Preset", options=["—"] + list(PRESETS), width=260)
        self.preset.param.watch(self._apply_preset, "value")
        return w

    def _set(self, name, value):
        if getattr(self.state, name) != value:
            try:
                setattr(self.state, name, value)
            except ValueError as exc:
                self._show([str(exc)])

    def _sync_limit(self):
        self.limit_slider.disabled = self.limit_off.value
        self._set("torque_limit", math.inf if self.limit_off.value else self.limit_slider.value)

    def _sync_r(self):
        self.r_slider.disabled = self.r_default.value
        self._set("slow_r", None if self.r_default.value else self.r_slider.value)

    def _apply_preset(self, event):
        if event.new in PRESETS:
            values = dict(_PAPER)
            values.update(PRESETS[event.new])
            self.state.param.update(**values)

    def _sync_widgets(self):
        """Reflect state values set from Python (URL, presets) in the custom widgets."""
        s = self.state
        target = math.log10(s.inertia_ratio)
        if abs(self.r0_slider.value - target) > 1e-9:
            self.r0_slider.value = target
        if self.limit_off.value != math.isinf(s.torque_limit):
            self.limit_off.value = math.isinf(s.torque_limit)
        if math.isfinite(s.torque_limit) and self.limit_slider.value != s.torque_limit:
            self.limit_slider.value = min(max(s.torque_limit, 0.2), 5.0)
        if self.r_default.value != (s.slow_r is None):
            self.r_default.value = s.slow_r is None
        if s.slow_r is not None and self.r_slider.value != s.slow_r:
            self.r_slider.value = min(max(s.slow_r, 0.1), 20.0)

    # -- layout ----------------------------------------------------------
    def _column(self, o):
        f = self.figs[o]
        return pn.Column(self.gains[o], f.plant_mag, f.plant_phase, f.closed, f.pole_fig, f.speed,
                         f.torque, sizing_mode="stretch_width")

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
            width=320)

    def __panel__(self):
        header = pn.Row(pn.pane.Markdown("## twomass — fast vs slow disturbance observer",
                                         margin=(0, 10)),
                        self._widgets["view"], self.preset, self.copy,
                        sizing_mode="stretch_width")
        body = pn.Row(self.controls(), pn.Row(self.columns["fast"], self.columns["slow"],
                                              sizing_mode="stretch_width"),
                      sizing_mode="stretch_width")
        return pn.Column(header, self.notice, body, sizing_mode="stretch_width")

    # -- updates ---------------------------------------------------------
    def _on_change(self, *events):
        self.update()

    def update(self):
        """Recompute everything for the current state and push it in one message."""
        self._sync_widgets()
        for o in OBSERVERS:
            self.columns[o].visible = self.state.view in ("both", o)
        try:
            res = compute(self.state)
        except ValueError as exc:
            self.error = str(exc)
            self._render_notice()
            self._publish_url()
            return
        self.error = ""
        with pn.io.hold():
            for o in OBSERVERS:
                self.figs[o].update(res)
                self.gains[o].object = _gains_html(o, res.gains[o], res.metrics[o],
                                                   res.metrics["pi"], res.verdict[o])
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
            parts.append("Cannot compute this combination (showing the last valid one): "
                         + html.escape(self.error))
        self.notice.object = "<br>".join(parts)
        self.notice.visible = bool(parts)

    def load_query(self, query) -> list[str]:
        """Apply a URL query field by field; returns (and shows) the notices."""
        values, notices = parse_query(query)
        merged = {k: getattr(self.state, k) for k in FIELDS}
        merged.update({k: v for k, v in values.items() if k in FIELDS})
        good, cross = resolve(merged)
        changed = {k: v for k, v in good.items() if getattr(self.state, k) != v}
        if "view" in values:
            changed["view"] = values["view"]
        if changed:
            self.state.param.update(**changed)
        self._show(notices + cross)
        for n in notices + cross:
            log.info("query: %s", re.sub(r"[^\x20-\x7e]", "?", n))
        return notices + cross


def _log_formatter():
    from bokeh.models import CustomJSTickFormatter

    return CustomJSTickFormatter(code="return Math.pow(10, tick).toPrecision(3)")


def _gains_html(o, rows, metrics, pi_metrics, verdict) -> str:
    title = "Fast observer (resonance ratio control)" if o == "fast" else "Slow observer"
    body = "".join(f"<tr><td>{html.escape(n)}</td><td><b>{html.escape(v)}</b></td>"
                   f"<td style='color:#777'>{html.escape(e)}</td></tr>" for n, v, e in rows)

    def m(d, k, fmt="{:.3g}"):
        v = d[k]
        return "∞" if isinstance(v, float) and math.isinf(v) else fmt.format(v)
    perf = (f"<tr><td>overshoot / settling</td><td><b>{m(metrics, 'overshoot', '{:.1%}')} / "
            f"{m(metrics, 'settling_time')} s</b></td><td style='color:#777'>PI: "
            f"{m(pi_metrics, 'overshoot', '{:.1%}')} / {m(pi_metrics, 'settling_time')} s</td></tr>"
            f"<tr><td>load dip / recovery</td><td><b>{m(metrics, 'dip')} / "
            f"{m(metrics, 'recovery_time')} s</b></td><td style='color:#777'>PI: "
            f"{m(pi_metrics, 'dip')} / {m(pi_metrics, 'recovery_time')} s</td></tr>")
    ok = "stable" in verdict and "UNSTABLE" not in verdict and "NOT" not in verdict
    color = "#2a7d2a" if ok else "#b00020"
    return (f"<h4 style='margin:4px 0'>{title}</h4><table style='font-size:12px'>"
            f"{body}{perf}</table><div style='font-size:12px;color:{color}'>"
            f"{html.escape(verdict)}</div>")
