"""Robustness-map tab: heat maps of a metric over inertia ratio × one model error.

The maps come from :func:`twomass.robustness_map` (one batch on numba threads, off the
server's event loop, with a progress bar); clicking a cell loads that scenario.
"""
from __future__ import annotations

import asyncio
import math
from functools import partial

import numpy as np
import panel as pn
from bokeh.events import Tap
from bokeh.models import ColorBar, ColumnDataSource, CustomJSTickFormatter, LinearColorMapper, Range1d
from bokeh.plotting import figure

import twomass as tm

OBSERVERS = ("fast", "slow")
AXES = {"err_JL": "load inertia error", "err_JM": "motor inertia error",
        "err_Ks": "shaft stiffness error"}
#: metric -> (label, colour range or None for the data range)
METRICS = {"overshoot": ("ω_L overshoot", (0.0, 1.0)), "dip": ("load-step dip of ω_L", None),
           "settling_time": ("settling time (s)", None), "iae": ("IAE", None),
           "stable": ("stable (1) / not (0)", (0.0, 1.0))}
LOG_LO, LOG_HI = math.log10(0.05), math.log10(20.0)
BEYOND = 1e300     # stands for inf in the image (drawn in the mapper's high colour)


def map_image(m: tm.RobustnessMap, observer: str, metric: str) -> np.ndarray:
    """The grid to draw: rows = error, columns = ratio; inf -> BEYOND, invalid -> BEYOND.

    Parameters
    ----------
    m : twomass.RobustnessMap
    observer, metric : str

    Returns
    -------
    numpy.ndarray
        float64, finite everywhere.
    """
    z = np.asarray(m.metrics[observer][metric], dtype=float)
    z = np.where(np.isfinite(z) & m.valid, z, BEYOND)
    return z


class RobustnessView(pn.viewable.Viewer):
    """Controls, progress and the two heat maps; ``load(changes)`` applies a clicked cell."""

    def __init__(self, state, load, **params):
        super().__init__(**params)
        self.state, self.load = state, load
        self.map: tm.RobustnessMap | None = None
        self.axis = pn.widgets.Select(label="Model-error axis", options={v: k for k, v in AXES.items()},
                                      value="err_JL", width=200)
        self.n = pn.widgets.Select(label="Cells per axis", options=[10, 20, 30, 50], value=30,
                                   width=120)
        self.metric = pn.widgets.Select(label="Metric", options={v[0]: k for k, v in METRICS.items()},
                                        value="overshoot", width=200)
        self.button = pn.widgets.Button(label="Compute maps", color="primary", width=150)
        self.progress = pn.indicators.Progress(value=0, max=100, width=200, visible=False)
        self.status = pn.pane.Markdown("Press *Compute maps* (fast and slow, all other settings "
                                       "as in the Compare tab). Click a cell to load it.",
                                       sizing_mode="stretch_width")
        self.button.on_click(self._run)
        self.metric.param.watch(lambda e: self._draw(), "value")
        self.sources = {o: ColumnDataSource(name=f"robustness_{o}", data={"image": []})
                        for o in OBSERVERS}
        self.unstable = {o: ColumnDataSource(data={"x": [], "y": []}) for o in OBSERVERS}
        self.point = ColumnDataSource(name="robustness_point", data={"x": [], "y": []})
        self.mapper = LinearColorMapper(palette="Viridis256", low=0, high=1, high_color="black",
                                        low_color="#440154")
        self.figs = {o: self._figure(o) for o in OBSERVERS}

    def _figure(self, o):
        f = figure(title=f"{o} observer", height=360, sizing_mode="stretch_width",
                   x_range=Range1d(LOG_LO, LOG_HI), y_range=Range1d(-0.5, 0.5),
                   tools="tap,pan,wheel_zoom,reset,save", toolbar_location="above")
        f.toolbar.logo = None
        f.image(image="image", x="x", y="y", dw="dw", dh="dh", source=self.sources[o],
                color_mapper=self.mapper)
        f.scatter("x", "y", source=self.unstable[o], marker="x", color="red", size=7,
                  line_width=2, legend_label="not stable")
        f.scatter("x", "y", source=self.point, marker="circle", size=14, fill_alpha=0,
                  line_color="white", line_width=3, legend_label="current settings")
        f.legend.location = "top_left"
        f.legend.label_text_font_size = "8pt"
        f.xaxis.formatter = CustomJSTickFormatter(code="return Math.pow(10, tick).toPrecision(2)")
        f.xaxis.axis_label = "inertia ratio R0 (log scale)"
        f.add_layout(ColorBar(color_mapper=self.mapper, width=10), "right")
        f.on_event(Tap, partial(self._tap, o))
        return f

    # -- computing -------------------------------------------------------
    def compute_now(self, progress=None):
        """Compute the maps for the current state synchronously (tests, scripts).

        Parameters
        ----------
        progress : callable, optional
            Called with the done fraction.

        Returns
        -------
        twomass.RobustnessMap
        """
        base = self.state.scenario("fast")
        n = int(self.n.value)
        self.map = tm.robustness_map(base, error_axis=self.axis.value, n_ratio=n, n_error=n,
                                     observers=OBSERVERS, progress=progress)
        self._draw()
        return self.map

    async def _run(self, event=None):
        doc = pn.state.curdoc
        self.button.disabled = True
        self.progress.value, self.progress.visible = 0, True
        self.status.object = "Computing…"

        def progress(f):   # from the worker thread: hand the value to the event loop
            doc.add_next_tick_callback(partial(setattr, self.progress, "value", int(100 * f)))

        try:
            base = self.state.scenario("fast")
            n = int(self.n.value)
            loop = asyncio.get_running_loop()
            self.map = await loop.run_in_executor(None, partial(
                tm.robustness_map, base, error_axis=self.axis.value, n_ratio=n, n_error=n,
                observers=OBSERVERS, progress=progress if doc is not None else None))
            self._draw()
        except ValueError as exc:
            self.status.object = f"Cannot compute the maps: {exc}"
        finally:
            self.button.disabled = False
            self.progress.visible = False

    # -- drawing ---------------------------------------------------------
    def _draw(self):
        m = self.map
        if m is None:
            return
        metric = self.metric.value
        label, rng = METRICS[metric]
        n_r, n_e = len(m.inertia_ratio), len(m.error)
        lr = np.log10(m.inertia_ratio)
        dx = (lr[-1] - lr[0]) / (n_r - 1)
        de = (m.error[-1] - m.error[0]) / (n_e - 1)
        images = {o: map_image(m, o, metric) for o in OBSERVERS}
        if rng is None:
            finite = np.concatenate([z[z < BEYOND] for z in images.values()])
            rng = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
            if rng[1] <= rng[0]:
                rng = (rng[0], rng[0] + 1.0)
        with pn.io.hold():
            self.mapper.update(low=rng[0], high=rng[1])
            for o in OBSERVERS:
                self.sources[o].data = {"image": [images[o]], "x": [lr[0] - dx / 2],
                                        "y": [m.error[0] - de / 2], "dw": [lr[-1] - lr[0] + dx],
                                        "dh": [m.error[-1] - m.error[0] + de]}
                bad = ~np.asarray(m.metrics[o]["stable"], dtype=bool)
                ie, jr = np.nonzero(bad)
                self.unstable[o].data = {"x": lr[jr].tolist(), "y": m.error[ie].tolist()}
                self.figs[o].title.text = f"{o} observer: {label}"
            self.mark_point()
            self.status.object = (f"{n_e} × {n_r} cells per observer, error axis "
                                  f"{AXES[m.error_axis]}; black: never settles or no design; "
                                  "red ×: not stable. Click a cell to load it.")

    def mark_point(self):
        """Move the 'current settings' marker to the state's point."""
        axis = self.axis.value if self.map is None else self.map.error_axis
        self.point.data = {"x": [math.log10(self.state.inertia_ratio)],
                           "y": [getattr(self.state, axis)]}

    def _tap(self, observer, event):
        if self.map is None or event.x is None or event.y is None:
            return
        i, j = self.map.nearest(10 ** event.x, event.y)
        try:
            scen = self.map.scenario(observer, i, j)
        except ValueError as exc:
            self.status.object = f"That cell has no scenario: {exc}"
            return
        self.load({"inertia_ratio": scen.inertia_ratio,
                   self.map.error_axis: getattr(scen, self.map.error_axis)})

    def __panel__(self):
        return pn.Column(
            pn.Row(self.axis, self.n, self.metric, self.button, self.progress),
            self.status,
            pn.Row(*[pn.pane.Bokeh(self.figs[o], sizing_mode="stretch_width") for o in OBSERVERS],
                   sizing_mode="stretch_width"),
            sizing_mode="stretch_width")
