"""Bokeh figures of one observer column; created once, updated by assigning source data."""
from __future__ import annotations

import html
import math

import numpy as np
from bokeh.models import ColumnDataSource, DataRange1d, HoverTool, Span
from bokeh.plotting import figure

COLORS = {"fast": "#1f77b4", "slow": "#d62728", "bare": "#7f7f7f", "pi": "#9467bd",
          "ref": "#2ca02c", "M": "#ff7f0e", "L": "#1f77b4", "Ts": "#8c564b", "dhat": "#17becf"}
TOOLS = "pan,wheel_zoom,box_zoom,reset,save"
DAMPING = (0.2, 0.5, 0.7)
#: Data groups, one per tab: time responses, frequency responses, poles.
GROUPS = ("time", "freq", "poles", "cdm")


def _range():
    """Auto range computed in the browser; not synced back (each sync costs a round trip)."""
    return DataRange1d(syncable=False)


def _fig(title, x_range=None, y_range=None, x_axis_type="linear", height=230, **kw):
    f = figure(title=title, height=height, sizing_mode="stretch_width", tools=TOOLS, 
               x_axis_type=x_axis_type, x_range=x_range if x_range is not None else _range(),
               y_range=y_range if y_range is not None else _range(), **kw)
    f.toolbar.logo = None
    return f


_DASH = {"solid": "", "dashed": "6,4", "dotted": "2,3"}


def _line(f, src, x, y, label, color, dash="solid", width=2):
    return f.line(x, y, source=src, color=color, line_dash=dash, line_width=width, name=label)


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
    return f'<div style="font-size:8pt;line-height:1.6">{"".join(items)}</div>'


def _hover(f, renderers, xname, xcol):
    f.add_tools(HoverTool(renderers=renderers, tooltips=[("", "$name"), (xname, f"@{xcol}{{0.000}}"),
                                                         ("value", "$y{0.0000}")]))


def _legend(f):
    """Minor ticks off: fewer visuals to look up and draw on every paint."""
    for axis in f.axis:
        axis.minor_tick_line_color = None


class ObserverFigures:
    """Sources and figures of one observer (``fast`` or ``slow``).

    Sources are named ``time_<obs>``, ``freq_<obs>``, ``poles_nominal_<obs>`` and
    ``poles_real_<obs>`` so that browser tests can find them.
    """

    def __init__(self, observer: str, ranges: dict):
        o = observer
        color = COLORS[o]
        self.observer = o
        self.time = ColumnDataSource(name=f"time_{o}", data={})
        self.freq = ColumnDataSource(name=f"freq_{o}", data={})
        self.pole_nom = ColumnDataSource(name=f"poles_nominal_{o}", data={"x": [], "y": []})
        self.pole_real = ColumnDataSource(name=f"poles_real_{o}", data={"x": [], "y": []})
        label = "fast observer" if o == "fast" else "slow observer"

        # plant seen by the PI (Bode)
        self.plant_mag = _fig(f"{label}: plant T_M' → ω_M (dB)", x_range=ranges["w"],
                              x_axis_type="log")
        r1 = _line(self.plant_mag, self.freq, "w", "bare_db", "without observer", COLORS["bare"])
        r2 = _line(self.plant_mag, self.freq, "w", "obs_db", "with observer", color)
        _hover(self.plant_mag, [r1, r2], "ω", "w")
        self.plant_phase = _fig("phase (deg)", x_range=ranges["w"], x_axis_type="log", height=170)
        r3 = _line(self.plant_phase, self.freq, "w", "bare_deg", "without observer", COLORS["bare"])
        r4 = _line(self.plant_phase, self.freq, "w", "obs_deg", "with observer", color)
        _hover(self.plant_phase, [r3, r4], "ω", "w")
        self.marks = []
        for f in (self.plant_mag, self.plant_phase):
            for name, dash in (("ω_a", "dashed"), ("ω_r", "dotted")):
                s = Span(location=1.0, dimension="height", line_color="black", line_dash=dash,
                         line_alpha=0.6, name=name)
                f.add_layout(s)
                self.marks.append((name, s))
            _legend(f)
        self.plant_mag.xaxis.axis_label = "ω (rad/s); dashed ω_a, dotted ω_r"

        # closed loop
        self.closed = _fig(f"{label}: closed loop (dB)", x_range=ranges["w"], x_axis_type="log")
        rs = [_line(self.closed, self.freq, "w", "ref_db", "ω_ref → ω_L", color),
              _line(self.closed, self.freq, "w", "load_db", "T_L → ω_L", COLORS["M"]),
              _line(self.closed, self.freq, "w", "pi_ref_db", "PI: ω_ref → ω_L", COLORS["pi"],
                    "dashed", 1),
              _line(self.closed, self.freq, "w", "pi_load_db", "PI: T_L → ω_L", COLORS["bare"],
                    "dashed", 1)]
        _hover(self.closed, rs, "ω", "w")
        _legend(self.closed)

        # poles
        self.pole_fig = _fig(f"{label}: closed-loop poles", height=260, match_aspect=False)
        rn = self.pole_fig.scatter("x", "y", source=self.pole_nom, marker="circle", size=8,
                                   fill_alpha=0.2, color=color, legend_label="nominal design",
                                   name="nominal")
        rr = self.pole_fig.scatter("x", "y", source=self.pole_real, marker="x", size=10,
                                   line_width=2, color="black", legend_label="real plant",
                                   name="real")
        self.pole_fig.legend.location = "top_left"
        self.pole_fig.legend.label_text_font_size = "8pt"
        for z in DAMPING:
            ang = math.pi - math.acos(z)
            for a in (ang, -ang):
                self.pole_fig.ray(x=[0], y=[0], length=0, angle=[a], line_color="gray",
                                  line_alpha=0.4, line_dash="dotted")
        self.pole_fig.add_layout(Span(location=0, dimension="height", line_color="black",
                                      line_alpha=0.5))
        self.pole_fig.add_tools(HoverTool(renderers=[rn, rr], tooltips=[
            ("", "$name"), ("Re", "@x{0.0000}"), ("Im", "@y{0.0000}")]))
        self.pole_fig.xaxis.axis_label = "Re (rad/s); dotted: damping 0.2, 0.5, 0.7"
        _legend(self.pole_fig)

        # time responses
        self.speed = _fig(f"{label}: speeds", x_range=ranges["t"], y_range=ranges["speed"])
        rs = [_line(self.speed, self.time, "t", "omega_ref", "ω_ref", COLORS["ref"], "dashed", 1),
              _line(self.speed, self.time, "t", "omega_M", "ω_M", COLORS["M"]),
              _line(self.speed, self.time, "t", "omega_L", "ω_L", COLORS["L"]),
              _line(self.speed, self.time, "t", "pi_omega_L", "PI: ω_L", COLORS["pi"], "dashed", 1)]
        _hover(self.speed, rs, "t", "t")
        _legend(self.speed)
        self.torque = _fig(f"{label}: torques", x_range=ranges["t"], y_range=ranges["torque"])
        rs = [_line(self.torque, self.time, "t", "T_M", "T_M", COLORS["M"]),
              _line(self.torque, self.time, "t", "T_s", "T_s", COLORS["Ts"]),
              _line(self.torque, self.time, "t", "d_hat", "d̂", COLORS["dhat"], "dotted", 1),
              _line(self.torque, self.time, "t", "pi_T_M", "PI: T_M", COLORS["pi"], "dashed", 1)]
        _hover(self.torque, rs, "t", "t")
        self.limits = [Span(location=v, dimension="width", line_color="red", line_dash="dashed",
                            line_alpha=0.7) for v in (1.2, -1.2)]
        for s in self.limits:
            self.torque.add_layout(s)
        self.torque.xaxis.axis_label = "t (s); red dashed: torque limit"
        _legend(self.torque)

        # coefficient diagram (Manabe): a_i / a_0 and γ_i, γ_i* on one log axis, i falling
        self.cdm = {k: ColumnDataSource(name=f"cdm_{k}_{o}", data={"i": [], k[0]: []} if k[0] == "a"
                                        else {"i": [], "g": [], "gs": []})
                    for k in ("a_nominal", "a_real", "g_nominal", "g_real")}
        self.cdm_fig = _fig(f"{label}: coefficient diagram", y_axis_type="log", height=300,
                            x_range=DataRange1d(flipped=True, syncable=False))
        rs = []
        for kind, dash, c in (("nominal", "solid", color), ("real", "dashed", "black")):
            rs += [_line(self.cdm_fig, self.cdm[f"a_{kind}"], "i", "a", f"a_i/a_0 {kind}", c, dash),
                   _line(self.cdm_fig, self.cdm[f"g_{kind}"], "i", "g", f"γ_i {kind}", COLORS["M"],
                         dash),
                   _line(self.cdm_fig, self.cdm[f"g_{kind}"], "i", "gs", f"γ_i* {kind}",
                         COLORS["bare"], dash, 1)]
            self.cdm_fig.scatter("i", "a", source=self.cdm[f"a_{kind}"], color=c, size=5)
            self.cdm_fig.scatter("i", "g", source=self.cdm[f"g_{kind}"], color=COLORS["M"], size=5)
        _hover(self.cdm_fig, rs, "i", "i")
        self.cdm_fig.xaxis.axis_label = "i (coefficient of s^i); stable if γ_i > 1.12 γ_i*"
        _legend(self.cdm_fig)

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
        if "time" in groups:
            _assign(self.time, res.time[o])
            lim = res.marks["torque_limit"]
            for span, sign in zip(self.limits, (1, -1)):
                span.visible = math.isfinite(lim)
                if math.isfinite(lim):
                    span.location = sign * lim
        if "freq" in groups:
            _assign(self.freq, res.freq[o])
            for name, span in self.marks:
                span.location = res.marks["omega_a" if name == "ω_a" else "omega_r"]
        if "poles" in groups:
            self.pole_nom.data = res.poles[o]["nominal"]
            self.pole_real.data = res.poles[o]["real"]
        if "cdm" in groups:
            for k, src in self.cdm.items():
                src.data = res.cdm[o][k]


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
    return {"w": _range(), "t": _range(), "speed": _range(), "torque": _range()}
