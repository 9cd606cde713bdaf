"""Bokeh figures of one observer column; created once, updated by assigning source data."""
from __future__ import annotations

import html
import math

import numpy as np
from bokeh.models import (BoxAnnotation, CDSView, ColumnDataSource, DataRange1d, GlyphRenderer,
                          GroupFilter, HoverTool, Line, Range1d, Span)
from bokeh.plotting import figure

#: Line colours: Okabe and Ito's colour-blind-safe palette (blue, vermillion, bluish green,
#: reddish purple; orange darkened to stand out on white), grey and near-black. Lines of one
#: figure that look alike under a deuteranopia or protanopia simulation differ in dash too
#: (tests/test_app_a11y.py checks every figure).
COLORS = {"fast": "#0072b2", "slow": "#d55e00", "notch": "#6a3d9a", "bare": "#595959",
          "pi": "#cc79a7",
          "ref": "#009e73", "M": "#b35900", "L": "#0072b2", "Ts": "#1a1a1a", "dhat": "#0072b2",
          "gamma": "#009e73"}
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"
DAMPING = (0.2, 0.5, 0.7)
#: Data groups, one per tab: time responses, frequency responses, poles, coefficient diagram,
#: the open loop's stability (Bode with its crossovers, Nyquist).
GROUPS = ("time", "freq", "poles", "cdm", "stability")


def _range():
    """Auto range computed in the browser; not synced back (each sync costs a round trip)."""
    return DataRange1d(syncable=False)


def _fig(title, x_range=None, y_range=None, x_axis_type="linear", height=230, **kw):
    f = figure(title=title, height=height, sizing_mode="stretch_width", tools=TOOLS,
               x_axis_type=x_axis_type, x_range=x_range if x_range is not None else _range(),
               y_range=y_range if y_range is not None else _range(), **kw)
    f.toolbar.logo = None
    return f


_DASH = {"solid": "", "dashed": "6,4", "dotted": "2,3", "dashdot": "6,3,2,3", "dotdash": "2,3,6,3"}
#: lines of the time figures: (time column, label, COLORS key, dash, width)
SPEED_LINES = (("omega_ref", "ω_ref", "ref", "dotted", 2), ("omega_M", "ω_M", "M", "dashed", 2),
               ("omega_L", "ω_L", "L", "solid", 2.5), ("pi_omega_L", "PI: ω_L", "pi", "dashdot", 1.5))
TORQUE_LINES = (("T_M", "T_M", "M", "solid", 2), ("T_s", "T_s", "Ts", "dashed", 2),
                ("d_hat", "d̂", "dhat", "dotted", 2), ("pi_T_M", "PI: T_M", "pi", "dashdot", 1.5))

#: The time columns the speed and torque plots draw (``t`` and the lines'): what the page gets.
PLOTTED = ("t",) + tuple(c for c, *_ in SPEED_LINES + TORQUE_LINES)


def _line(f, src, x, y, label, color, dash="solid", width=2, view=None):
    """A line renderer; BokehJS derives its non-selected look (two models fewer than f.line).

    ``view``: a CDSView shared by the lines of one source (all its rows; two models per line
    fewer than one view each).
    """
    r = GlyphRenderer(data_source=src, view=view or CDSView(), name=label, glyph=Line(
        x=x, y=y, line_color=color, line_dash=dash, line_width=width))
    f.renderers.append(r)
    return r


#: The pinned run's lines: wide, faint and grey, drawn below the current run's.
PINNED = {"line_color": "#7a7a7a", "line_alpha": 0.45, "line_width": 4}
#: The pinned run's columns drawn: on the time plots and on the Bode plots
#: (:meth:`ObserverFigures.pin`).
PINNED_COLUMNS = ("t", "omega_L", "T_M")
PINNED_FREQ_COLUMNS = ("w", "obs_db", "ref_db")


def _pinned_line(f, src, x, y):
    """A pinned-run line of ``f`` (unnamed: not in the legend), under the other lines."""
    r = GlyphRenderer(data_source=src, view=CDSView(), level="underlay",
                      glyph=Line(x=x, y=y, **PINNED))
    f.renderers.insert(0, r)
    return r


def legend_html(fig) -> str:
    """A legend for a figure as HTML (drawn once by the browser, not on every canvas paint).

    Parameters
    ----------
    fig : bokeh.plotting.figure
        Its named line renderers are the entries.

    Returns
    -------
    str
        Inline SVG line samples with their labels.
    """
    items = []
    for r in fig.renderers:
        g = getattr(r, "glyph", None)
        if not r.name or g is None or type(g).__name__ != "Line":
            continue
        label, color, width = r.name, g.line_color, g.line_width
        dash = g.line_dash if isinstance(g.line_dash, str) else ",".join(map(str, g.line_dash))
        items.append(f'<span style="white-space:nowrap;margin-right:12px">'
                     f'<svg width="26" height="8"><line x1="0" y1="4" x2="26" y2="4" '
                     f'stroke="{color}" stroke-width="{width}" stroke-dasharray="{_DASH.get(dash, dash)}"/>'
                     f'</svg> {html.escape(label)}</span>')
    return (f'<div class="tm-legend" style="font-size:var(--tm-note-font, 8pt);line-height:1.6">'
            f'{"".join(items)}</div>')


def _hover(f, renderers, xname, xcol):
    f.add_tools(HoverTool(renderers=renderers, tooltips=[("", "$name"), (xname, f"@{xcol}{{0.000}}"),
                                                         ("value", "$y{0.0000}")]))


def _legend(f):
    """Minor ticks off: fewer visuals to look up and draw on every paint."""
    for axis in f.axis:
        axis.minor_tick_line_color = None


#: Font sizes of the figures (title, axis labels, tick labels, a Bokeh legend's labels):
#: normal (Bokeh's defaults; the pole map's legend 8pt) and in presentation mode.
FONTS = {False: ("13px", "13px", "11px", "8pt"), True: ("19px", "16px", "16px", "16px")}
#: Heights (px) of the speed and torque figures: normal, and in presentation mode (both
#: observers' two figures on a 1366 x 768 screen).
TIME_HEIGHT = {False: 230, True: 215}


def _style(fig, presenting: bool) -> None:
    """A figure's fonts for normal or presentation mode."""
    title, label, tick, legend = FONTS[presenting]
    if fig.title is not None:
        fig.title.text_font_size = title
    for axis in fig.axis:
        axis.axis_label_text_font_size = label
        axis.major_label_text_font_size = tick
    for lg in fig.legend:
        lg.label_text_font_size = legend


def _member(group, k):
    """A figure of a group as an attribute (building the group on first access)."""
    return property(lambda self: self.figures(group)[k])


class ObserverFigures:
    """Sources and figures of one observer (``fast`` or ``slow``).

    Sources are created at once and named ``time_<obs>``, ``freq_<obs>``,
    ``poles_nominal_<obs>``, ``poles_real_<obs>`` and ``cdm_<kind>_<obs>`` so that browser
    tests can find them. The figures of a group are built when first asked for
    (:meth:`figures`), so a session's document only holds the tabs that were opened.
    """

    def __init__(self, observer: str, ranges: dict):
        o = observer
        self.observer = o
        self.label = {"fast": "fast observer", "slow": "slow observer", "notch": "PI + notch",
                      "pi": "plain PI"}[o]
        self.color = COLORS[o]
        self.ranges = ranges
        self.time = ColumnDataSource(name=f"time_{o}", data={})
        self.freq = ColumnDataSource(name=f"freq_{o}", data={})
        self.pole_nom = ColumnDataSource(name=f"poles_nominal_{o}", data={"x": [], "y": []})
        self.pole_real = ColumnDataSource(name=f"poles_real_{o}", data={"x": [], "y": []})
        self.cdm = {k: ColumnDataSource(name=f"cdm_{k}_{o}", data={"i": [], k[0]: []} if k[0] == "a"
                                        else {"i": [], "g": [], "gs": []})
                    for k in ("a_nominal", "a_real", "g_nominal", "g_real")}
        self.open_loop = ColumnDataSource(name=f"open_loop_{o}", data={})
        # a loaded measurement of the plant (the Identify tab), over its "without observer"
        self.measured = ColumnDataSource(name=f"measured_{o}", data={"w": [], "db": [], "deg": []})
        self.crossings = ColumnDataSource(name=f"crossings_{o}", data={
            "w": [], "db": [], "deg": [], "x": [], "y": [], "kind": []})
        self.levels = ColumnDataSource(name=f"phase_levels_{o}", data={"y": []})
        # the pinned run "A" (faint grey, no legend entry: the pin's line says what it is)
        self.pinned_time = ColumnDataSource(name=f"pinned_time_{o}",
                                            data={c: [] for c in PINNED_COLUMNS})
        self.pinned_freq = ColumnDataSource(name=f"pinned_freq_{o}",
                                            data={c: [] for c in PINNED_FREQ_COLUMNS})
        self.annotated = ColumnDataSource(name=f"annotations_{o}",
                                          data={"x": [], "y": [], "marker": []})
        self.marks, self.limits, self.annotation_marks = [], [], {}
        self.show_annotations = True
        self.presenting = False
        self._figs: dict[str, list] = {}
        self._views: dict[int, CDSView] = {}      # id(source) -> the view its lines share
        self._res = None

    def _line(self, f, src, *args, **kw):
        """A line of ``f`` on ``src``, sharing the source's one CDSView."""
        if id(src) not in self._views:
            self._views[id(src)] = CDSView()
        return _line(f, src, *args, view=self._views[id(src)], **kw)

    def figures(self, group: str) -> list:
        """The figures of one group (``GROUPS``), built on the first call.

        Parameters
        ----------
        group : {"time", "freq", "poles", "cdm"}

        Returns
        -------
        list of bokeh.plotting.figure
        """
        if group not in self._figs:
            self._figs[group] = getattr(self, f"_build_{group}")()
            if self.presenting:
                self._present(group)
            if self._res is not None:
                self._marks(self._res, group)
        return self._figs[group]

    def pin(self, res) -> None:
        """Show the pinned run's ω_L, T_M, observed plant and ω_ref → ω_L (``res``: its
        ``compute.Results``; None: no pin). Call inside ``pn.io.hold()``."""
        o = self.observer
        if res is None:
            self.pinned_time.data = {c: [] for c in PINNED_COLUMNS}
            self.pinned_freq.data = {c: [] for c in PINNED_FREQ_COLUMNS}
            return
        cols = {k: res.time[o][k] for k in PINNED_COLUMNS}
        rows = shown_rows(cols)
        self.pinned_time.data = {k: np.asarray(v)[rows] for k, v in cols.items()}
        self.pinned_freq.data = {k: res.freq[o][k] for k in PINNED_FREQ_COLUMNS}

    def present(self, on: bool) -> None:
        """Presentation mode on or off for every built figure and those built later (call
        inside ``pn.io.hold()``)."""
        self.presenting = bool(on)
        for group in self._figs:
            self._present(group)

    def _present(self, group: str) -> None:
        for fig in self._figs[group]:
            _style(fig, self.presenting)
        if group == "time":
            for fig in self._figs[group]:
                fig.height = TIME_HEIGHT[self.presenting]

    def built(self, group: str) -> bool:
        """Whether the figures of ``group`` exist (are, or were, in a document)."""
        return group in self._figs

    speed, torque = _member("time", 0), _member("time", 1)
    plant_mag, plant_phase, closed = _member("freq", 0), _member("freq", 1), _member("freq", 2)
    pole_fig, cdm_fig = _member("poles", 0), _member("cdm", 0)
    ol_mag, ol_phase, nyquist = (_member("stability", 0), _member("stability", 1),
                                 _member("stability", 2))
    #: the figure attributes, in the order of the tabs
    FIGURES = ("speed", "torque", "plant_mag", "plant_phase", "closed", "pole_fig", "cdm_fig",
               "ol_mag", "ol_phase", "nyquist")

    def _build_stability(self):
        """The open speed loop L (broken at the PI's speed measurement): Bode with its gain
        crossovers (○, |L| = 1) and phase crossovers (□, L real and negative), and the Nyquist
        plot with −1, the unit circle and the same points."""
        label, color, w = self.label, self.color, self.ranges["w"]
        gain = CDSView(filter=GroupFilter(column_name="kind", group="gain"))
        phase = CDSView(filter=GroupFilter(column_name="kind", group="phase"))
        mag = _fig(f"{label}: open loop L = C·P (dB)", x_range=w, x_axis_type="log")
        mag.add_layout(Span(location=0, dimension="width", line_color="black", line_alpha=0.5))
        r1 = self._line(mag, self.open_loop, "w", "db", "|L|", color)
        deg = _fig("phase of L (deg)", x_range=w, x_axis_type="log", height=190)
        deg.hspan(y="y", source=self.levels, line_color="black", line_alpha=0.5,
                  line_dash="dashed")
        r2 = self._line(deg, self.open_loop, "w", "deg", "∠L", color)
        nyq = _fig(f"{label}: Nyquist plot of L", height=330, match_aspect=True)
        nyq.circle(x=0, y=0, radius=1, fill_alpha=0, line_color="gray", line_dash="dotted")
        nyq.add_layout(Span(location=0, dimension="width", line_color="gray", line_alpha=0.4))
        nyq.add_layout(Span(location=0, dimension="height", line_color="gray", line_alpha=0.4))
        self._line(nyq, self.open_loop, "x", "y", "ω > 0", color)
        flip = CDSView()
        r4 = GlyphRenderer(data_source=self.open_loop, view=flip, name="ω < 0 (mirror)",
                           glyph=Line(x="x", y="ny", line_color=color, line_dash="dashed",
                                      line_width=1))
        nyq.renderers.append(r4)
        nyq.scatter(x=[-1.0], y=[0.0], marker="x", size=12, line_width=3, color="black")
        for f, (xc, yc) in ((mag, ("w", "db")), (deg, ("w", "deg")), (nyq, ("x", "y"))):
            f.scatter(xc, yc, source=self.crossings, view=gain, marker="circle", size=9,
                      fill_color="white", line_color="black", line_width=2)
            f.scatter(xc, yc, source=self.crossings, view=phase, marker="square", size=9,
                      fill_color="white", line_color="black", line_width=2)
        _hover(mag, [r1], "ω", "w")
        _hover(deg, [r2], "ω", "w")
        mag.yaxis.axis_label = "|L| (dB)"
        mag.xaxis.axis_label = "ω (rad/s)"
        deg.yaxis.axis_label = "∠L (deg); dashed: −180° (mod 360°)"
        deg.xaxis.axis_label = "ω (rad/s); ○ |L| = 1 (phase margin), □ ∠L = −180° (gain margin)"
        nyq.xaxis.axis_label = "Re L (radius |L|, beyond |L| = 1: 1 + ln|L|); × −1"
        nyq.yaxis.axis_label = "Im L"
        for f in (mag, deg, nyq):
            _legend(f)
        return [mag, deg, nyq]

    def _build_freq(self):
        label, color, w = self.label, self.color, self.ranges["w"]
        mag = _fig(f"{label}: plant T_M' → ω_M (dB)", x_range=w, x_axis_type="log")
        r1 = self._line(mag, self.freq, "w", "bare_db", "without observer", COLORS["bare"],
                        "dashed")
        r2 = self._line(mag, self.freq, "w", "obs_db", "with observer", color)
        _hover(mag, [r1, r2], "ω", "w")
        phase = _fig("phase (deg)", x_range=w, x_axis_type="log", height=170)
        r3 = self._line(phase, self.freq, "w", "bare_deg", "without observer", COLORS["bare"],
                        "dashed")
        r4 = self._line(phase, self.freq, "w", "obs_deg", "with observer", color)
        _hover(phase, [r3, r4], "ω", "w")
        for f in (mag, phase):
            for name, dash in (("ω_a", "dashed"), ("ω_r", "dotted")):
                s = Span(location=1.0, dimension="height", line_color="black", line_dash=dash,
                         line_alpha=0.6, name=name)
                f.add_layout(s)
                self.marks.append((name, s))
            _legend(f)
        mag.xaxis.axis_label = "ω (rad/s); dashed ω_a, dotted ω_r"
        mag.yaxis.axis_label = "|ω_M / T_M'| (dB re 1 rad/s per N m)"
        phase.xaxis.axis_label = "ω (rad/s)"
        phase.yaxis.axis_label = "phase (deg)"
        closed = _fig(f"{label}: closed loop (dB)", x_range=w, x_axis_type="log")
        rs = [self._line(closed, self.freq, "w", "ref_db", "ω_ref → ω_L", color),
              self._line(closed, self.freq, "w", "load_db", "T_L → ω_L", COLORS["M"], "dashed"),
              self._line(closed, self.freq, "w", "pi_ref_db", "PI: ω_ref → ω_L", COLORS["pi"],
                         "dotted", 1.5),
              self._line(closed, self.freq, "w", "pi_load_db", "PI: T_L → ω_L", COLORS["bare"],
                         "dashdot", 1.5)]
        _hover(closed, rs, "ω", "w")
        for f, y in ((mag, "db"), (phase, "deg")):
            f.scatter("w", y, source=self.measured, size=3, color="black", alpha=0.6,
                      legend_label="measured", name="measured")
        _pinned_line(mag, self.pinned_freq, "w", "obs_db")
        _pinned_line(closed, self.pinned_freq, "w", "ref_db")
        closed.xaxis.axis_label = "ω (rad/s)"
        closed.yaxis.axis_label = "|ω_L/ω_ref| (dB), |ω_L/T_L| (dB re 1 rad/s per N m)"
        _legend(closed)
        return [mag, phase, closed]

    def _build_poles(self):
        f = _fig(f"{self.label}: closed-loop poles", height=260, match_aspect=False)
        rn = f.scatter("x", "y", source=self.pole_nom, marker="circle", size=8, fill_alpha=0.2,
                       color=self.color, legend_label="nominal design", name="nominal")
        rr = f.scatter("x", "y", source=self.pole_real, marker="x", size=10, line_width=2,
                       color="black", legend_label="real plant", name="real")
        f.legend.location = "top_left"
        f.legend.label_text_font_size = FONTS[False][3]
        angles = [s * (math.pi - math.acos(z)) for z in DAMPING for s in (1, -1)]
        f.ray(x=[0] * len(angles), y=[0] * len(angles), length=0, angle=angles,
              line_color="gray", line_alpha=0.4, line_dash="dotted")     # damping lines
        f.add_layout(Span(location=0, dimension="height", line_color="black", line_alpha=0.5))
        f.add_tools(HoverTool(renderers=[rn, rr], tooltips=[
            ("", "$name"), ("Re", "@x{0.0000}"), ("Im", "@y{0.0000}")]))
        f.xaxis.axis_label = "Re (rad/s); dotted: damping 0.2, 0.5, 0.7"
        f.yaxis.axis_label = "Im (rad/s)"
        _legend(f)
        return [f]

    def _build_time(self):
        label, r = self.label, self.ranges
        speed = _fig(f"{label}: speeds", x_range=r["t"], y_range=r["speed"])
        torque = _fig(f"{label}: torques", x_range=r["t"], y_range=r["torque"])
        for f, lines in ((speed, SPEED_LINES), (torque, TORQUE_LINES)):
            rs = [self._line(f, self.time, "t", col, name, COLORS[c], dash, width)
                  for col, name, c, dash, width in lines]
            _hover(f, rs, "t", "t")
        for f, col in ((speed, "omega_L"), (torque, "T_M")):
            _pinned_line(f, self.pinned_time, "t", col)
        speed.xaxis.axis_label = "t (s)"
        speed.yaxis.axis_label = "speed (rad/s)"
        torque.yaxis.axis_label = "torque (N m)"
        _legend(speed)
        self._annotations(speed)
        self.limits = [Span(location=v, dimension="width", line_color="red", line_dash="dashed",
                            line_alpha=0.7) for v in (1.2, -1.2)]
        for s in self.limits:
            torque.add_layout(s)
        torque.xaxis.axis_label = "t (s); red dashed: torque limit"
        _legend(torque)
        return [speed, torque]

    def _annotations(self, speed) -> None:
        """Where the metrics are (``compute.annotate``): the ±2 % band, the settling and the
        recovery times, the overshoot's peak (▽) and the load dip's lowest point (△)."""
        a = self.annotation_marks
        a["band"] = BoxAnnotation(bottom=0.98, top=1.02, fill_color=COLORS["ref"],
                                  fill_alpha=0.12, line_alpha=0, name="settle_band")
        a["settled"] = Span(location=0, dimension="height", line_color=COLORS["ref"],
                            line_dash="dotdash", line_width=1.5, name="settled_at")
        a["recovered"] = Span(location=0, dimension="height", line_color=COLORS["M"],
                              line_dash="dotdash", line_width=1.5, name="recovered_at")
        for m in a.values():
            speed.add_layout(m)
        speed.scatter("x", "y", source=self.annotated, marker="marker", size=11,
                      line_color="black", fill_alpha=0, line_width=1.5)

    def _show_annotations(self, res) -> None:
        """Place (or hide) the annotations of the speed plot."""
        ann = res.annotations.get(self.observer) if res is not None else None
        if not self.annotation_marks or ann is None:
            return
        a, on = self.annotation_marks, self.show_annotations
        lo, hi = ann["band"]
        a["band"].update(bottom=lo, top=hi, visible=on and lo < hi)
        for key, at in (("settled", ann["settled_at"]), ("recovered", ann["recovered_at"])):
            a[key].visible = on and at is not None
            if at is not None:
                a[key].location = at
        points = [(p, m) for p, m in ((ann["peak"], "inverted_triangle"),
                                      (ann["dip_at"], "triangle")) if p is not None and on]
        self.annotated.data = {"x": [p[0] for p, _ in points], "y": [p[1] for p, _ in points],
                               "marker": [m for _, m in points]}

    def annotate(self, on: bool) -> None:
        """Annotations on or off (call inside ``pn.io.hold()``)."""
        self.show_annotations = bool(on)
        self._show_annotations(self._res)

    def _build_cdm(self):
        # coefficient diagram (Manabe): a_i / a_0 and γ_i, γ_i* on one log axis, i falling
        f = _fig(f"{self.label}: coefficient diagram", y_axis_type="log", height=300,
                 x_range=DataRange1d(flipped=True, syncable=False))
        rs = []
        for kind, dash, limit, c in (("nominal", "solid", "dotted", self.color),
                                     ("real", "dashed", "dotdash", "black")):
            a, g = self.cdm[f"a_{kind}"], self.cdm[f"g_{kind}"]
            rs += [self._line(f, a, "i", "a", f"a_i/a_0 {kind}", c, dash),
                   self._line(f, g, "i", "g", f"γ_i {kind}", COLORS["gamma"], dash),
                   self._line(f, g, "i", "gs", f"γ_i* {kind}", COLORS["bare"], limit, 1.5)]
            f.scatter("i", "a", source=a, color=c, size=5)
            f.scatter("i", "g", source=g, color=COLORS["gamma"], size=5, marker="square")
        _hover(f, rs, "i", "i")
        f.xaxis.axis_label = "i (coefficient of s^i); stable if γ_i > 1.12 γ_i*"
        f.yaxis.axis_label = "a_i / a_0 and γ_i (log scale)"
        _legend(f)
        return [f]

    def update(self, res, groups=GROUPS) -> None:
        """Assign new data of some groups (call inside ``pn.io.hold()``).

        Parameters
        ----------
        res : compute.Results
            The data.
        groups : iterable of {"time", "freq", "poles", "cdm"}
            What to push: the dashboard pushes hidden tabs' groups only once they are shown.
        """
        o = self.observer
        self._res = res
        if "time" in groups:
            cols = {k: v for k, v in res.time[o].items() if k in PLOTTED}
            rows = shown_rows(cols)
            _assign(self.time, {k: np.asarray(v)[rows] for k, v in cols.items()})
        if "freq" in groups:
            _assign(self.freq, res.freq[o])
        if "poles" in groups:
            self.pole_nom.data = res.poles[o]["nominal"]
            self.pole_real.data = res.poles[o]["real"]
        if "cdm" in groups:
            for k, src in self.cdm.items():
                src.data = res.cdm[o][k]
        if "stability" in groups:
            ol = res.open_loop[o]
            _assign(self.open_loop, {**ol["curve"], "ny": -ol["curve"]["y"]})
            self.crossings.data = ol["points"]
            self.levels.data = {"y": ol["levels"]}
        for g in groups:
            self._marks(res, g)

    def _marks(self, res, group):
        """Torque-limit and ω_a / ω_r marks of a built group."""
        if group == "time" and self.built("time"):
            self._show_annotations(res)
            lim = res.marks["torque_limit"]
            for span, sign in zip(self.limits, (1, -1)):
                span.visible = math.isfinite(lim)
                if math.isfinite(lim):
                    span.location = sign * lim
        elif group == "freq" and self.built("freq"):
            for name, span in self.marks:
                span.location = res.marks["omega_a" if name == "ω_a" else "omega_r"]


#: Buckets of the time responses sent to the page: each keeps its first and last sample and
#: every column's smallest and largest (so every peak and dip is drawn exactly), ~2-3 points a
#: bucket. A plot a few hundred pixels wide shows no more, and a key press repaints faster.
TIME_BUCKETS = 300


def shown_rows(columns: dict, buckets: int = TIME_BUCKETS) -> np.ndarray:
    """Rows of the time responses the plots show (sorted sample indices).

    Parameters
    ----------
    columns : dict of str -> 1-D array
        Columns of equal length n (``compute.Results.time[observer]``).
    buckets : int
        The samples are cut into runs of ceil(n / buckets) samples (at most this many runs;
        the last one shorter).

    Returns
    -------
    numpy.ndarray of int
        Every bucket's first and last index and the index of each column's minimum and
        maximum in it; all indices when n <= 2 * buckets.
    """
    n = len(next(iter(columns.values())))
    if n <= 2 * buckets:
        return np.arange(n)
    k = -(-n // buckets)                          # samples per bucket (ceil)
    starts = np.arange(0, n, k)
    rows = [starts, np.minimum(starts + k - 1, n - 1)]
    for v in columns.values():
        v = np.asarray(v, dtype=float)
        pad = np.full(len(starts) * k - n, np.nan)
        blocks = np.concatenate([v, pad]).reshape(len(starts), k)
        finite = np.where(np.isfinite(blocks), blocks, np.nan)
        if np.isnan(finite).all(axis=1).any():    # a bucket with no finite value: keep it all
            return np.arange(n)
        rows += [starts + np.nanargmin(finite, axis=1), starts + np.nanargmax(finite, axis=1)]
    return np.unique(np.concatenate(rows))


def _assign(source, data: dict) -> None:
    """Send only the columns that changed (each column is one websocket buffer)."""
    old = source.data
    if set(old) != set(data):
        source.data = data
        return
    changed = {k: v for k, v in data.items()
               if not (len(old[k]) == len(v) and np.array_equal(old[k], v))}
    if changed:
        source.data.update(changed)


def shared_ranges() -> dict:
    """Ranges shared by both observer columns (linked zoom)."""
    return {"w": _range(), **{k: Range1d(0, 1) for k in FITTED}}


#: shared time-figure ranges the server fits to the data -> the time columns they span
FITTED = {"t": ("t",), "speed": tuple(line[0] for line in SPEED_LINES),
          "torque": tuple(line[0] for line in TORQUE_LINES)}


class RangeFitter:
    """Fits the shared time ranges to new data on the server, unless the user has zoomed.

    A DataRange1d fits itself in the browser during a paint, and its change then asks every
    linked figure for a second paint; ranges set with the data arrive in the same message and
    the figures paint once. The ranges stay synced with the browser (zoom and pan come back):
    a range the user moved keeps its place, and its reset (reset_start/reset_end, always the
    latest fit) hands it back to the fitting.

    Parameters
    ----------
    ranges : dict
        ``shared_ranges()``.
    """

    def __init__(self, ranges: dict):
        self.ranges = ranges
        self._fitted: dict[str, tuple[float, float]] = {}

    def fit(self, res, pinned=None, observers=None) -> None:
        """Fit to ``res.time`` (a ``compute.Results``) and the lines drawn of a pinned run's
        (``pinned``: its Results, or None) of the columns shown (``observers``; default all);
        call inside ``pn.io.hold()``."""
        shown = [o for o in res.time if observers is None or o in observers]
        for key, cols in FITTED.items():
            parts = [res.time[o][c] for o in shown for c in cols]
            if pinned is not None:
                parts += [pinned.time[o][c] for o in pinned.time for c in cols
                          if c in PINNED_COLUMNS and o in shown]
            v = np.concatenate([np.asarray(x, dtype=float).ravel() for x in parts])
            v = v[np.isfinite(v)]
            if v.size == 0:
                continue
            lo, hi = float(v.min()), float(v.max())
            if key != "t":          # 5 % margins, as DataRange1d's default padding
                pad = 0.05 * (hi - lo) or 0.05 * max(abs(hi), 1.0)
                lo, hi = lo - pad, hi + pad
            rng = self.ranges[key]
            if self._fitted.get(key) in (None, (rng.start, rng.end)):
                rng.update(start=lo, end=hi)
            rng.update(reset_start=lo, reset_end=hi)
            self._fitted[key] = (lo, hi)
