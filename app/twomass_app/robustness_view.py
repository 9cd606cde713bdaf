"""Robustness-map tab: heat maps of a metric over inertia ratio × one model error.

The maps come from :func:`twomass.robustness_map` (one batch on numba threads, off the
server's event loop, with a progress bar); clicking a cell loads that scenario.
"""
from __future__ import annotations

import html
import math
from functools import partial

import numpy as np
import panel as pn
from bokeh.events import Tap
from bokeh.models import ColorBar, ColumnDataSource, CustomJSTickFormatter, LinearColorMapper, Range1d
from bokeh.plotting import figure

import twomass as tm

from .compat import guard_client_changes, skip_server_debounce
from .controls import refusal
from .jobs import MAPS, Busy, MapJob
from .layout import COLUMNS_CSS, FLOW_CSS, WRAP_CSS, touch
from .state import FIELDS, PAGE_KEYS, same, value_text

#: The maps drawn side by side: the paper's two observers and the drive vendors' PI + notch.
OBSERVERS = ("fast", "slow", "notch")
#: Their figures' titles.
TITLES = {"fast": "fast observer", "slow": "slow observer", "notch": "PI + notch"}
AXES = {"err_JL": "load inertia error", "err_JM": "motor inertia error",
        "err_Ks": "shaft stiffness error"}
#: metric -> (label, colour range or None for the data range)
METRICS = {"overshoot": ("ω_L overshoot (fraction of the step)", (0.0, 1.0)),
           "dip": ("load-step dip of ω_L (rad/s)", None),
           "settling_time": ("settling time (s)", None), "iae": ("IAE ∫|ω_ref − ω_L| dt (rad)", None),
           "stable": ("stable (1) / not (0)", (0.0, 1.0))}
LOG_LO, LOG_HI = math.log10(0.05), math.log10(20.0)
CELLS = (10, 20, 30, 50)
BEYOND = 1e300     # stands for inf in the image (drawn in the mapper's high colour)
#: Most integration steps one click may ask for (both observers, every cell): ~10x the default
#: 30 x 30 map. Heavier settings get fewer cells per axis.
MAX_MAP_STEPS = 20_000_000


def map_steps(base: tm.Scenario, axis: str, n: int) -> int:
    """Integration steps of an n x n map of both observers (the cells' own step counts).

    It builds every cell's Scenario: run it where the map runs, not on the event loop.
    """
    ratios = np.geomspace(*tm.robustness.RATIO_RANGE, n)
    errors = np.linspace(*tm.robustness.ERROR_RANGE, n)
    total = 0
    for r in ratios:
        try:
            column = base.replace(inertia_ratio=float(r))
        except ValueError:           # no design at this ratio: the map skips the column
            continue
        for e in errors:
            try:
                cell = column.replace(**{axis: float(e)})
            except ValueError:
                continue
            total += tm.simulation_steps(cell, n_points=tm.robustness.MAP_N_POINTS)
    return total * len(OBSERVERS)


def map_cells(base: tm.Scenario, axis: str, n: int) -> tuple[int, str]:
    """Cells per axis that fit :data:`MAX_MAP_STEPS` (at most ``n``) and what was reduced.

    Raises
    ------
    ValueError
        When even the fewest cells per axis need more (the notice says what to shorten).
    """
    asked = None
    for m in sorted((c for c in CELLS if c <= n), reverse=True):
        steps = map_steps(base, axis, m)
        asked = steps if asked is None else asked
        if steps <= MAX_MAP_STEPS:
            return m, ("" if m == n else
                       f"{m} cells per axis instead of {n}: {n} × {n} would need "
                       f"{asked:.2g} integration steps; a map may take {MAX_MAP_STEPS:.2g}")
    raise ValueError(f"even {min(CELLS)} × {min(CELLS)} cells need {steps:.2g} integration "
                     f"steps, more than the {MAX_MAP_STEPS:.2g} a map may take: shorten the "
                     "simulated time t_end")


def plan_and_map(base: tm.Scenario, axis: str, n: int, progress=None):
    """The map of at most n x n cells that fits the budget, and what was reduced ("" if not)."""
    m, note = map_cells(base, axis, n)
    return tm.robustness_map(base, error_axis=axis, n_ratio=m, n_error=m, observers=OBSERVERS,
                             progress=progress), note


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
    """Controls, progress and the two heat maps of the store's state; ``load(changes)``
    applies a clicked cell. It follows the state: the marker of the current settings moves,
    and a map computed for other settings says so.
    """

    def __init__(self, store, load, **params):
        super().__init__(**params)
        self.store, self.state, self.load = store, store.state, load
        self.refuse = store.refuse
        self.map: tm.RobustnessMap | None = None
        self._base: tm.Scenario | None = None     # the settings the map was computed for
        self.axis = pn.widgets.Select(label="Model-error axis", options={v: k for k, v in AXES.items()},
                                      value="err_JL", width=200)
        self.n = pn.widgets.Select(label="Cells per axis", options=list(CELLS), value=30,
                                   width=120)
        self.metric = pn.widgets.Select(label="Metric", options={v[0]: k for k, v in METRICS.items()},
                                        value="overshoot", width=200)
        self.button = pn.widgets.Button(label="Compute maps", color="primary", width=150)
        for w in (self.axis, self.n, self.metric, self.button):
            touch(w)                       # 40 px touch targets on a phone
        self.progress = pn.indicators.Progress(value=0, max=100, width=200, visible=False)
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", disable_math=True)
        self._say("Press “Compute maps” (fast and slow, all other settings as in the Compare "
                  "tab). Click a cell to load it.")
        self.stale = pn.pane.HTML("", visible=False, sizing_mode="stretch_width",
                                  disable_math=True, name="robustness_stale",
                                  stylesheets=[".tm-stale { background: #fdecea; border: 1px "
                                               "solid #e6a19a; padding: 4px 10px; }"])
        for w in (self.axis, self.n, self.metric):
            skip_server_debounce(w)
        for w in (self.axis, self.n, self.metric, self.button):
            guard_client_changes(w, lambda prop, raw, w=w: self.refuse(
                w.label, refusal(prop, raw, "is not one of the choices")
                + (f"; kept {w.value}" if prop == "value" else "")))
        self.button.on_click(self._run)
        self._job: MapJob | None = None
        self.metric.param.watch(lambda e: self._draw(), "value")
        self.axis.param.watch(lambda e: self.follow_state(), "value")
        self.n.param.watch(lambda e: self.follow_state(), "value")
        self.sources = {o: ColumnDataSource(name=f"robustness_{o}", data={"image": []})
                        for o in OBSERVERS}
        self.unstable = {o: ColumnDataSource(data={"x": [], "y": []}) for o in OBSERVERS}
        self.point = ColumnDataSource(name="robustness_point", data={"x": [], "y": []})
        self.mapper = LinearColorMapper(palette="Viridis256", low=0, high=1, high_color="black",
                                        low_color="#440154")
        self._images, self._bars = {}, {}
        self.figs = {o: self._figure(o) for o in OBSERVERS}
        self.state.param.watch(lambda *events: self.follow_state(), list(FIELDS))

    def _figure(self, o):
        f = figure(title=TITLES[o], height=360, sizing_mode="stretch_width",
                   x_range=Range1d(LOG_LO, LOG_HI), y_range=Range1d(-0.5, 0.5),
                   tools="tap,pan,wheel_zoom,reset,save", toolbar_location="above")
        f.toolbar.logo = None
        self._images[o] = f.image(image="image", x="x", y="y", dw="dw", dh="dh",
                                  source=self.sources[o], color_mapper=self.mapper)
        f.scatter("x", "y", source=self.unstable[o], marker="x", color="red", size=7,
                  line_width=2, legend_label="not stable")
        f.scatter("x", "y", source=self.point, marker="circle", size=14, fill_alpha=0,
                  line_color="white", line_width=3, legend_label="current settings")
        f.legend.location = "top_left"
        f.legend.label_text_font_size = "8pt"
        f.xaxis.formatter = CustomJSTickFormatter(code="return Math.pow(10, tick).toPrecision(2)")
        f.xaxis.axis_label = "inertia ratio R0 (log scale)"
        f.yaxis.axis_label = f"{AXES[self.axis.value]} (fraction: 0.1 = +10 %)"
        self._bars[o] = ColorBar(color_mapper=self.mapper, width=10,
                                 title=METRICS[self.metric.value][0])
        f.add_layout(self._bars[o], "right")
        f.on_event(Tap, partial(self._tap, o))
        return f

    def _say(self, text: str) -> None:
        """The status line, as escaped text."""
        self.status.object = f"<p>{html.escape(text)}</p>"

    # -- computing -------------------------------------------------------
    def _cells(self) -> int:
        """Cells per axis, checked on the server (a client may send any value)."""
        n = self.n.value
        if isinstance(n, bool) or n not in CELLS:
            raise ValueError(f"Cells per axis must be one of {', '.join(map(str, CELLS))}, "
                             f"got {str(n)[:20]!r}")
        return int(n)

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
        n = self._cells()
        self.map = tm.robustness_map(base, error_axis=self.axis.value, n_ratio=n, n_error=n,
                                     observers=OBSERVERS, progress=progress)
        self._base = base
        self._draw()
        return self.map

    def _run(self, event=None):
        """The button: queue a map for the current settings (one per page, see :mod:`.jobs`)."""
        if self._job is not None:
            self.refuse("Compute maps", "a map for this page is already being computed or "
                        "waiting; it is shown when it is done")
            return
        try:
            base = self.state.scenario("fast")
            n = self._cells()
        except ValueError as exc:
            self._say(f"Cannot compute the maps: {exc}")
            return
        doc = pn.state.curdoc
        job = MapJob(doc if doc is not None and doc.session_context else None,
                     partial(plan_and_map, base, self.axis.value, n),
                     self._place, self._progress, partial(self._done, base))
        # running from here on: without a session the map may be done before submit returns
        self._job = job
        self.button.disabled = True
        self.progress.value, self.progress.visible = 0, True
        try:
            MAPS.submit(job)
        except Busy as exc:
            self._job = None
            self.button.disabled, self.progress.visible = False, False
            self._say(f"The server is busy ({exc}); please press “Compute maps” again in a "
                      "minute.")

    def _place(self, n):
        if n == 0:
            self._say("Computing…")
        else:
            self._say(f"Waiting for the server: {n} map{'s' if n > 1 else ''} before this one.")

    def _progress(self, fraction):
        self.progress.value = int(100 * fraction)

    def _done(self, base, result, error):
        # the map counts as running until it is shown (as in the Tolerances tab: without a
        # session this runs on the worker thread)
        try:
            self.button.disabled = False
            self.progress.visible = False
            if isinstance(error, ValueError):
                self._say(f"Cannot compute the maps: {error}")
                return
            if error is not None:     # a defect (logged with its traceback), not an input
                self._say(f"The map computation failed ({type(error).__name__}); please "
                          "report this with the link.")
                return
            (self.map, reduced), self._base = result, base
            self._draw()
            if reduced:
                self._say(self.status_text() + f" ({reduced}.)")
        finally:
            self._job = None

    def close(self):
        """The page has closed: its map leaves the queue (or stops after its current chunk)."""
        if self._job is not None:
            MAPS.cancel(self._job)
            self._job = None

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
                self.figs[o].title.text = f"{TITLES[o]}: {label}"
                self.figs[o].yaxis.axis_label = (f"{AXES[m.error_axis]} "
                                                 "(fraction: 0.1 = +10 %)")
                self._bars[o].title = label
            self._say(self.status_text())
            self.follow_state()

    def status_text(self) -> str:
        """What the map on screen shows."""
        m = self.map
        return (f"{len(m.error)} × {len(m.inertia_ratio)} cells per observer, error axis "
                f"{AXES[m.error_axis]}; black: never settles or no design; red ×: not stable. "
                "Click a cell to load it.")

    def differences(self) -> list[str]:
        """How the current settings differ from those the map was computed for (empty: current).

        The map's own axes (the inertia ratio and its error axis) may differ: they only move
        the marker. Changing the error axis or the cells per axis makes the map out of date.
        """
        if self.map is None or self._base is None:
            return []
        axis = self.map.error_axis
        out = []
        if self.axis.value != axis:
            out.append(f"error axis {AXES[axis]} (now {AXES.get(self.axis.value, '?')})")
        if self.n.value != len(self.map.error):
            out.append(f"{len(self.map.error)} cells per axis (now {self.n.value})")
        now = self.state.values()
        for name in now:
            if name in ("inertia_ratio", axis, *PAGE_KEYS):
                continue
            was = getattr(self._base, name)
            if not same(was, now[name]):
                out.append(f"{name} = {value_text(was)} (now {value_text(now[name])})")
        return out

    def follow_state(self):
        """Move the 'current settings' marker; say so when the map is out of date.

        Called from widget watchers, which Panel may run inside a button's event without the
        document lock: Bokeh models are changed under ``pn.io.hold()`` (Panel then sends the
        changes itself).
        """
        axis = self.axis.value if self.map is None else self.map.error_axis
        diff = self.differences()
        text = ("" if not diff else "<div class='tm-stale' role='status'><b>Out of date.</b> "
                "These maps were computed for " + html.escape("; ".join(diff))
                + ". Press <i>Compute maps</i> for the current settings.</div>")
        alpha = 0.35 if diff else 1.0
        with pn.io.hold():
            self.point.data = {"x": [math.log10(self.state.inertia_ratio)],
                               "y": [getattr(self.state, axis)]}
            if self.stale.object != text:
                self.stale.object = text
            self.stale.visible = bool(diff)
            for r in self._images.values():
                if r.glyph.global_alpha != alpha:
                    r.glyph.global_alpha = alpha

    def _tap(self, observer, event):
        x, y = event.x, event.y
        source = f"Robustness map ({TITLES[observer]})"
        if self.map is None:
            self.refuse(source, "there is no map yet to load a cell from: press Compute maps")
            return
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                   and math.isfinite(v) for v in (x, y)):
            self.refuse(source, "the click has no position on the map; nothing loaded")
            return
        if not (LOG_LO - 0.5 <= x <= LOG_HI + 0.5 and -1.0 <= y <= 1.0):
            self.refuse(source, "the click is outside the map; nothing loaded")
            return
        i, j = self.map.nearest(10 ** x, y)
        try:
            scen = self.map.scenario(observer, i, j)
        except ValueError as exc:
            self._say(f"That cell has no scenario: {exc}")
            return
        self.load({"inertia_ratio": scen.inertia_ratio,
                   self.map.error_axis: getattr(scen, self.map.error_axis)})

    def __panel__(self):
        return pn.Column(
            pn.Row(self.axis, self.n, self.metric, self.button, self.progress,
                   stylesheets=[WRAP_CSS]),          # on a phone: wrapped, one map per line
            self.stale, self.status,
            pn.Row(*[pn.pane.Bokeh(self.figs[o], sizing_mode="stretch_width") for o in OBSERVERS],
                   sizing_mode="stretch_width", stylesheets=[COLUMNS_CSS, FLOW_CSS]),
            sizing_mode="stretch_width")
