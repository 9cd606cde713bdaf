"""The Identify tab: a measured frequency response in, a plant out (:func:`twomass.identify`).

A measurement (an uploaded CSV or a shipped example, :mod:`twomass.examples`) is read and fitted
on the server; the page shows the measured and fitted Bode plots, the parameters with their
95 % intervals, and a button that makes the identified plant the page's plant
(:func:`plant_changes`). The measurement itself is the store's (:attr:`.store.Store.measurement`),
not the link's: the link carries the plant's parameters once they are used. While a
measurement is loaded the Compare tab's plant Bode plot overlays it and each column's gains
table gives the margins on it (:func:`measured_margin_rows`).
"""
from __future__ import annotations

import html
import logging
import math

import numpy as np
import panel as pn
from bokeh.models import CDSView, ColumnDataSource, GroupFilter

import twomass as tm
from twomass.examples import EXAMPLES, example_path
from twomass.identification import PARAMETERS

from .compat import guard_client_changes
from .controls import refusal
from .exports import uploaded
from .figures import COLORS, _fig, _legend
from .jobs import Latest
from .layout import touch
from .tables import table_html, table_pane

#: Fields in seconds, rad (an angle at the same speeds), N m and N m s/rad that follow the
#: plant's scales.
TIME_FIELDS = ("t_end", "disturbance_time", "sample_time", "backlash")
TORQUE_FIELDS = ("disturbance_step", "torque_limit")
DAMPING_FIELDS = ("friction_M", "friction_L")
UNITS = {"J_M": "kg m²", "J_L": "kg m²", "K_s": "N m/rad", "c_s": "N m s/rad", "delay": "ms"}
NO_EXAMPLE = "(an example measurement)"
log = logging.getLogger("twomass.app")


def _round(v: float) -> float:
    return float(f"{v:.4g}") if v and math.isfinite(v) else v


def plant_changes(fit: tm.Identification, fields: dict) -> tuple[dict, str]:
    """The state changes of "Use this plant", and a sentence saying what they are.

    The plant fields (:meth:`twomass.Identification.scenario_fields`) become the identified
    ones and the model errors 0 (the measurement is the real machine). The experiment keeps its shape on the new plant:
    times scale with the plant's time unit √(J/K_s), and so do angles (the backlash) at the
    same speeds; torques scale with J·ω·√(K_s/J) = √(J K_s) (a speed step accelerates the same
    normalized way, and the shaft's twist T/K_s keeps its ratio to the backlash), frictions
    (torque per speed) with the torque's factor times the time's. Values are rounded to 4
    significant digits (short links).

    Parameters
    ----------
    fit : twomass.Identification
    fields : dict
        The state's current Scenario fields.
    """
    new = fit.scenario_fields()
    old_base = math.sqrt(fields["K_s"] / fields["J_total"])       # rad/s: the plant's unit
    new_base = math.sqrt(new["K_s"] / new["J_total"])
    k_time = old_base / new_base
    k_torque = math.sqrt(new["J_total"] * new["K_s"]) / math.sqrt(fields["J_total"] * fields["K_s"])
    k_damp = k_torque * k_time
    changes = {k: _round(v) for k, v in new.items()}
    changes.update(err_JM=0.0, err_JL=0.0, err_Ks=0.0)
    for names, k in ((TIME_FIELDS, k_time), (TORQUE_FIELDS, k_torque), (DAMPING_FIELDS, k_damp)):
        for name in names:
            v = fields[name]
            if v and math.isfinite(v):
                changes[name] = _round(v * k)
    said = (f"The page's plant is now the identified one (J_total = {changes['J_total']:g} kg m², "
            f"K_s = {changes['K_s']:g} N m/rad, R0 = {changes['inertia_ratio']:g}, "
            f"c_s = {changes['shaft_damping']:g} N m s/rad), with no model error; times and "
            f"the backlash scaled by {k_time:.4g} and torques by {k_torque:.4g} to its time "
            f"unit √(J/K_s).")
    return changes, said


def measured_margin_rows(fit: tm.Identification, scenario: tm.Scenario, observer: str):
    """Gains-table rows: the column's controller's margins on the measured response, next to
    the model's (:func:`twomass.measured_margins`); a sampled controller's continuous design."""
    sampled = scenario.sample_time > 0
    s = scenario.replace(sample_time=0.0, computation_delay=False) if sampled else scenario
    loop = s.loop(observer)
    m = tm.measured_margins(loop, fit.measured)
    f = fit.measured.omega / (2 * math.pi)
    where = f"on the measurement ({f[0]:.3g}-{f[-1]:.3g} Hz" + (
        ", continuous controller)" if sampled else ")")
    gm = ("∞" if math.isinf(m.gain_margin) else
          f"{m.gain_margin:.4g} ({20 * math.log10(m.gain_margin):.3g} dB)")
    pm = "∞" if math.isinf(m.phase_margin) else f"{m.phase_margin:.4g}°"
    w_gm = "" if math.isnan(m.omega_gain) else f"at ω = {m.omega_gain:.4g} rad/s; "
    w_pm = "" if math.isnan(m.omega_phase) else f"at ω = {m.omega_phase:.4g} rad/s; "
    return [("gain margin, measured plant", gm, w_gm + where),
            ("phase margin, measured plant", pm, w_pm + where)]


def bode_of(fr: tm.FrequencyResponse, h=None) -> dict:
    """Bode columns of a response (``f`` Hz, ``w`` rad/s, ``db``, ``deg``): the measured
    one, or ``h`` at its frequencies; the phase unwrapped to start within 180° of -90°."""
    h = fr.response if h is None else h
    deg = np.degrees(np.unwrap(np.angle(h)))
    # the rigid body's -90° at the lowest frequency: a whole number of turns off it is removed
    deg = deg - 360.0 * np.round((deg[0] + 90.0) / 360.0)
    return {"f": fr.omega / (2 * math.pi), "w": fr.omega, "db": 20 * np.log10(np.abs(h)),
            "deg": deg}


class IdentifyView(pn.viewable.Viewer):
    """Upload or pick a measurement, see the fit, use the plant."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        # two to a line, each at least 150 px (a phone's 390 px hold both; Bokeh gives a row
        # of fixed-width items their sum as its least width, which widened the page to 570 px)
        narrow = dict(sizing_mode="stretch_width", min_width=150, max_width=400)
        self.upload = touch(pn.widgets.FileInput(accept=".csv", multiple=False,
                                                 label="Measurement (.csv)", **narrow))
        self.example = touch(pn.widgets.Select(
            label="Example measurement", options=[NO_EXAMPLE, *EXAMPLES], value=NO_EXAMPLE,
            **narrow))
        self.use = touch(pn.widgets.Button(label="Use this plant", color="primary",
                                           disabled=True, width=150))
        self.clear = touch(pn.widgets.Button(label="Clear measurement", disabled=True, width=160))
        guard_client_changes(self.example, lambda prop, raw, *why: store.refuse(
            "Example measurement", refusal(prop, raw, "is not one of the examples")))
        guard_client_changes(self.upload, self._refused)
        self.upload.param.watch(self._on_upload, "value")
        self.example.param.watch(self._on_example, "value")
        self.use.on_click(lambda event: self.use_plant())
        self.clear.on_click(lambda event: self.store.set_measurement(None))
        self.status = pn.pane.HTML("", name="identify_status", sizing_mode="stretch_width",
                                   margin=(0, 10))
        self.table = table_pane(name="identify_table")
        self.measured = ColumnDataSource(name="identify_measured",
                                         data={"f": [], "w": [], "db": [], "deg": [], "fit": []})
        self.fitted = ColumnDataSource(name="identify_fitted",
                                       data={"f": [], "w": [], "db": [], "deg": []})
        self.mag, self.phase = self._figures()
        self.said, self.reading = "", ""
        self.jobs = Latest(store.jobs.doc)      # the page's identifications, one at a time
        store.param.watch(lambda event: self._show(), "measurement")
        self._show()

    # -- the ways in (every one checked on the server) ----------------------------------------
    def _on_upload(self, event) -> None:
        chosen = uploaded(self.upload, event.new)
        if chosen is None:
            return
        data, name = chosen
        try:
            self.load(data, name or "the uploaded file")
        finally:
            self.upload.clear()

    def _refused(self, prop, raw, *why) -> None:
        """A tampered upload (not base64, a foreign property): a notice, and the input cleared
        so that the next file is read again."""
        try:
            self.store.refuse("In the file", f"the upload could not be read ({prop}); nothing "
                                             "changed")
        finally:
            self.upload.clear()

    def _on_example(self, event) -> None:
        name = event.new
        if name in EXAMPLES:
            self.load(example_path(name), name)

    def load(self, data, name: str) -> None:
        """Read and fit a measurement (bytes or a path) off the event loop (a 2 MB file takes
        ~0.5 s; one at a time per page, the newest wins); a notice naming the file if it cannot
        be used, and the measurement before it stays."""
        def work():
            try:
                return tm.identify(tm.read_measurement(data, name=name))
            except ValueError as exc:
                return exc

        self.reading = name
        self._show_status()
        self.jobs.submit(work, lambda out, error: self._loaded(name, out, error))

    def _loaded(self, name: str, out, error) -> None:
        self.reading = ""
        if error is not None:                   # a defect, not an input: say so, keep the rest
            log.error("identification failed", exc_info=error)
            out = ValueError(f"the fit failed ({type(error).__name__}); please report this")
        if isinstance(out, ValueError):
            self.store.refuse(f"In the file {name[:80]!r}", f"{out}; nothing changed")
            self._show_status()
            return
        self.said = ""
        self.store.set_measurement(out)

    def use_plant(self) -> None:
        """Make the identified plant the page's (a click the disabled button should not send
        changes nothing and says so)."""
        fit = self.store.measurement
        if fit is None:
            self.store.refuse("Use this plant", "no measurement is loaded: nothing was changed")
            return
        changes, said = plant_changes(fit, self.store.fields())
        notices = self.store.apply(changes, source="Use this plant")
        self.said = said if not notices else ""
        self._show_status()

    # -- what the tab shows ------------------------------------------------------------------
    def _figures(self):
        mag = _fig("Measured and fitted T_M → ω_M (dB)", x_axis_type="log", height=260)
        phase = _fig("phase (deg)", x_axis_type="log", height=200, x_range=mag.x_range)
        for f, y in ((mag, "db"), (phase, "deg")):
            # filled: the points fitted; hollow: those left out (beyond the first mode's band)
            for group, fill, label in (("fitted", 1.0, "measured, fitted"),
                                       ("left out", 0.0, "measured, left out of the fit")):
                f.scatter("f", y, source=self.measured, size=4, color=COLORS["bare"],
                          fill_alpha=fill, legend_label=label, name=f"measured {group}",
                          view=CDSView(filter=GroupFilter(column_name="fit", group=group)))
            f.line("f", y, source=self.fitted, color=COLORS["fast"], line_width=2,
                   legend_label="fitted model", name="fitted")
        # where the curves are not: below the falling magnitude, above the phase's -90°
        mag.legend.location, phase.legend.location = "bottom_left", "top_left"
        for f in (mag, phase):
            f.xaxis.axis_label = "frequency (Hz)"
            _legend(f)
        mag.yaxis.axis_label = "|ω_M / T_M| (dB re 1 rad/s per N m)"
        phase.yaxis.axis_label = "phase (deg)"
        return mag, phase

    def _show(self) -> None:
        fit = self.store.measurement
        with pn.io.hold():
            self.use.disabled = self.clear.disabled = fit is None
            if fit is None:
                self.measured.data = {k: [] for k in self.measured.data}
                self.fitted.data = {k: [] for k in self.fitted.data}
                self.table.object = ""
            else:
                m = bode_of(fit.measured)
                self.measured.data = {**m, "fit": np.where(fit.used, "fitted", "left out")}
                self.fitted.data = bode_of(fit.measured, fit.fitted)
                self.table.object = self._table(fit)
            self._show_status()

    def _show_status(self) -> None:
        fit = self.store.measurement
        if self.reading:
            text = f"Reading and fitting {html.escape(self.reading[:80])} …"
        elif fit is None:
            text = ("No measurement loaded. Upload a CSV (a frequency response: frequency_hz, "
                    "magnitude_db, phase_deg and optionally coherence; or a time trace: t, T_M, "
                    "omega_M), or pick an example.")
        else:
            fr = fit.measured
            lo, hi = (w / (2 * math.pi) for w in fit.band)
            kind = ("a time trace, read through Welch's method" if fr.source == "trace"
                    else "a frequency response")
            text = (f"<b>{html.escape(fr.name or 'measurement')}</b>: {kind}, {len(fr)} "
                    f"frequencies; fitted {int(fit.used.sum())} from {lo:.4g} to {hi:.4g} Hz; "
                    f"NRMSE {fit.nrmse_db:.1f} dB.")
            if self.said:
                text += " " + html.escape(self.said)
        self.status.object = f'<p class="tm-identify-status" role="status">{text}</p>'

    def _table(self, fit: tm.Identification) -> str:
        rows = []
        for name in PARAMETERS:
            v, (lo, hi) = fit.values[name], fit.ci[name]
            k = 1e3 if name == "delay" else 1.0
            rows.append((name, f"{v * k:.5g}", f"{lo * k:.5g} … {hi * k:.5g}", UNITS[name]))
        p = fit.plant
        rows += [("R0 = J_L/J_M", f"{p.inertia_ratio:.4g}", "", "eq. (5)"),
                 ("ω_a, ω_r", f"{p.omega_a:.4g}, {p.omega_r:.4g}", "", "rad/s, eqs. (3), (4)")]
        return table_html("identify", ("parameter", "value", "95 % interval", "unit"), rows,
                          widths=("25%", "25%", "30%", "20%"), num_cols=(1, 2))

    def __panel__(self):
        intro = pn.pane.Markdown(
            "Identify the plant from a measurement of motor torque to motor speed: the fit "
            "starts from the resonance and anti-resonance, then weighted least squares on the "
            "complex response give J_M, J_L, K_s, c_s and a delay with 95 % intervals. "
            "**Use this plant** makes it the page's plant (the link then carries its "
            "parameters, not the data); while a measurement is loaded, the Compare tab "
            "overlays it on the plant's Bode plot and gives each controller's margins on it. "
            f"Files up to {tm.measurement.MAX_BYTES / 1e6:g} MB.", sizing_mode="stretch_width")
        return pn.Column(
            intro,
            pn.Row(self.upload, self.example, sizing_mode="stretch_width"),
            pn.Row(self.use, self.clear),
            self.status, self.table,
            pn.pane.Bokeh(self.mag, sizing_mode="stretch_width"),
            pn.pane.Bokeh(self.phase, sizing_mode="stretch_width"),
            sizing_mode="stretch_width", name="identify")
