"""The Tolerances tab: how likely each observer meets a specification with every tolerance at once.

The user sets the spread of each toleranced field about the page's value (uniform, clipped to the
field's bounds) and the specification; :func:`twomass.monte_carlo` runs at a few inertia ratios
(:data:`RATIOS`) and the tab shows the probability of meeting the specification against R0 per
observer (95 % Wilson intervals), the distribution of one metric at one R0, and the failing
samples, each of which can be loaded into the Compare tab. The work is a queued job
(:data:`.jobs.MAPS`, as the robustness maps: progress, cancel, a bound per page) run on this
server's threads, or on the Dask cluster named by ``TWOMASS_DASK_SCHEDULER`` when the server has
one; the tab says which.
"""
from __future__ import annotations

import html
import math
import time
from functools import partial

import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource, FixedTicker, Whisker
from bokeh.plotting import figure

import twomass as tm
from twomass import tolerance
from twomass.scenario import BOUNDS

from .compat import guard_client_changes, skip_server_debounce
from .controls import refusal
from .figures import COLORS
from .jobs import MAPS, Busy, Cancelled, MapJob
from .layout import touch
from .tables import table_html, table_pane

#: The inertia ratios the probability is computed at (log-spaced over the paper's range).
RATIOS = (0.2, 0.5, 1.0, 2.0, 5.0, 10.0)
#: Samples per inertia ratio a page may ask for (the bound of local work: at most
#: 6 × 1,000 × 2 = 12,000 runs, ~4 s on two cores).
SAMPLES = (100, 200, 500, 1000)
OBSERVERS = ("fast", "slow")
#: Toleranced fields: (label, kind, default). "±": uniform within ± the value about the page's
#: value; "0..": uniform from 0 to the value; "±%": ± that fraction of the page's value.
SPREADS = {"err_JL": ("load inertia error ±", "±", 0.2),
           "err_JM": ("motor inertia error ±", "±", 0.1),
           "err_Ks": ("stiffness error ±", "±", 0.1),
           "backlash": ("backlash up to (rad)", "0..", 0.02),
           "torque_limit": ("torque limit ± (fraction)", "±%", 0.2)}
METRICS = {"overshoot": "overshoot", "settling_time": "settling time (s)",
           "dip": "load dip (rad/s)", "recovery_time": "recovery (s)",
           "peak_torque": "peak torque (N m)", "iae": "IAE"}

#: Inputs two to a line, 170 px each: a phone's 390 px hold a pair (Bokeh gives a row of
#: fixed-width items their sum as its least width; a stretching number input collapsed to 0 px
#: on a phone).
NARROW = dict(width=170)
#: Seconds before a scheduler that did not answer is tried again.
RETRY_S = 60.0
#: Address -> (time.monotonic() of the failed attempt, why).
_UNREACHABLE: dict = {}
#: The failing samples' only choice while there are none.
NO_FAILING = {"none (compute first, or every sample met the spec)": "none"}


def _in_range(w, value):
    """A number entry's value, or a ValueError saying its range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or not w.start <= value <= w.end:
        raise ValueError(f"must be a number in [{w.start:g}, {w.end:g}], got {str(value)[:20]}")
    return value


def pairs(*widgets) -> list:
    """Rows of two widgets."""
    return [pn.Row(*widgets[k:k + 2], sizing_mode="stretch_width")
            for k in range(0, len(widgets), 2)]


def where_work_runs():
    """(client, what the tab says): the Dask client of ``TWOMASS_DASK_SCHEDULER`` when the
    server has one and it answers, else ``False`` (this server's threads: see
    :func:`twomass.tolerance.environment_client`). Called off the event loop: connecting can
    take :data:`twomass.tolerance.CONNECT_TIMEOUT`; an unreachable scheduler is tried again
    after :data:`RETRY_S`."""
    address = tolerance.scheduler_address()
    if not address:
        return False, where_said()
    failed = _UNREACHABLE.get(address)
    if failed is None or time.monotonic() - failed[0] > RETRY_S:
        try:
            return tolerance.environment_client(), where_said()
        except ValueError as exc:
            failed = _UNREACHABLE[address] = (time.monotonic(), str(exc))
    return False, f"on this server's threads: {failed[1]}"


def where_said() -> str:
    """Where a press of the button runs, as the tab says it before the press."""
    address = tolerance.scheduler_address()
    return f"on the Dask cluster at {address}" if address else "on this server's threads"


def spread_of(values: dict, fields: dict) -> dict:
    """The ``spread`` of :func:`twomass.monte_carlo` for the tab's entries about the page's
    fields (each range clipped to its field's bounds; a zero entry leaves the field fixed)."""
    out = {}
    for name, width in values.items():
        kind = SPREADS[name][1]
        if not width > 0:
            continue
        lo_b, hi_b = BOUNDS[name]
        v = fields[name]
        if kind == "0..":
            lo, hi = 0.0, width
        elif kind == "±%":
            if not math.isfinite(v):
                continue                      # no limit: nothing to spread
            lo, hi = v * (1 - width), v * (1 + width)
        else:
            lo, hi = v - width, v + width
        lo, hi = max(lo, lo_b), min(hi, hi_b)
        if hi > lo:
            out[name] = ("uniform", lo, hi)
    return out


def tolerance_curve(base: tm.Scenario, spread: dict, spec: dict, n: int, client=False,
                    progress=None) -> dict:
    """The Monte Carlo at each of :data:`RATIOS` (seed = its index): R0 -> MonteCarloResult,
    or the ValueError that R0 gives (e.g. no slow design). ``client`` as in
    :func:`twomass.monte_carlo` (default: this machine's threads)."""
    out = {}
    for k, r in enumerate(RATIOS):
        def sub(f, k=k):
            if progress is not None:
                progress((k + f) / len(RATIOS))
        try:
            out[r] = tm.tolerance.monte_carlo(base.replace(inertia_ratio=r), spread, n,
                                              spec=spec, seed=k, observers=OBSERVERS,
                                              client=client, progress=sub)
        except Cancelled:
            raise
        except ValueError as exc:
            out[r] = exc
    return out


def probability_table(res: dict) -> str:
    """The curve as a table: per R0 and observer, P(spec met) and its 95 % interval in % (one
    decimal), or why that R0 has no result."""
    rows = []
    for r, m in res.items():
        if isinstance(m, Exception):
            rows.append((f"{r:g}", *(str(m) for _ in OBSERVERS)))
        else:
            rows.append((f"{r:g}", *(f"{100 * m.probability[o]:.1f} % [{100 * m.interval[o][0]:.1f}"
                                     f" … {100 * m.interval[o][1]:.1f}]" for o in OBSERVERS)))
    return table_html("tolerances", ("R0", *(f"{o} observer" for o in OBSERVERS)), rows,
                      caption="P(spec met) [95 % Wilson interval] by inertia ratio",
                      num_cols=(1, 2), min_width=300)


class ToleranceView(pn.viewable.Viewer):
    """Spreads, specification, the probability curve, one metric's distribution, failing
    samples (``load(changes)`` applies one to the page)."""

    def __init__(self, store, load, **params):
        super().__init__(**params)
        self.store, self.load = store, load
        self.result: dict | None = None
        self._job: MapJob | None = None
        self.inputs = {name: touch(pn.widgets.FloatInput(
            label=label, value=default, start=0.0, end=BOUNDS[name][1] if kind != "±%" else 0.9,
            step=0.01, **NARROW)) for name, (label, kind, default) in SPREADS.items()}
        self.max_overshoot = touch(pn.widgets.FloatInput(label="overshoot at most", value=0.5,
                                                         start=0.0, end=100.0, step=0.05,
                                                         **NARROW))
        self.max_settling = touch(pn.widgets.FloatInput(label="settling time at most (s)",
                                                        value=20.0, start=0.0, end=1e6,
                                                        **NARROW))
        self.stable = pn.widgets.Checkbox(name="and stable", value=True)
        self.n = touch(pn.widgets.Select(label="Samples per R0", options=list(SAMPLES),
                                         value=200, **NARROW))
        self.metric = touch(pn.widgets.Select(label="Distribution of",
                                              options={v: k for k, v in METRICS.items()},
                                              value="overshoot", **NARROW))
        self.at = touch(pn.widgets.Select(label="at R0", options=list(RATIOS), value=1.0,
                                          **NARROW))
        self.failing = touch(pn.widgets.Select(label="Failing samples (at this R0)",
                                               options=dict(NO_FAILING), value="none",
                                               sizing_mode="stretch_width", min_width=150))
        self.button = touch(pn.widgets.Button(label="Compute tolerances", color="primary",
                                              width=180))
        self.cancel = touch(pn.widgets.Button(label="Cancel", width=100, disabled=True))
        self.load_button = touch(pn.widgets.Button(label="Load into Compare", width=170,
                                                   disabled=True))
        for w in (self.n, self.metric, self.at, self.failing):
            skip_server_debounce(w)          # (and a refused value is sent back at once)
            guard_client_changes(w, lambda prop, raw, *why, w=w: store.refuse(
                w.label, refusal(prop, raw, "is not one of the choices")))
        # Panel's FloatInput does not enforce start/end on the server (nan, inf, 1e308 and -1
        # are taken silently): each value is checked here, as a link's is
        for w in (*self.inputs.values(), self.max_overshoot, self.max_settling):
            guard_client_changes(w, lambda prop, raw, *why, w=w: store.refuse(
                w.label, (why[0] if why else refusal(prop, raw, "is not allowed here"))
                + f"; kept {w.value:g}"), check=partial(_in_range, w))
        self.progress = pn.indicators.Progress(value=0, max=100, width=200, visible=False)
        self.status = pn.pane.HTML("", sizing_mode="stretch_width", name="tolerance_status")
        self.table = table_pane(name="tolerance_table")
        self.curve = {o: ColumnDataSource(name=f"tolerance_curve_{o}",
                                          data={"r": [], "p": [], "lo": [], "hi": []})
                      for o in OBSERVERS}
        self.hist = {o: ColumnDataSource(name=f"tolerance_hist_{o}",
                                         data={"left": [], "right": [], "count": []})
                     for o in OBSERVERS}
        self.figs = self._figures()
        self.button.on_click(lambda e: self.run())
        self.cancel.on_click(lambda e: self.stop())
        self.load_button.on_click(lambda e: self.load_failing())
        for w in (self.metric, self.at):
            w.param.watch(lambda e: self._draw(), "value")
        self.failing.param.watch(lambda e: self._failing_changed(), "value")
        self._say_idle()

    # -- computing ------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        self.status.object = f'<p role="status">{html.escape(text)}</p>'

    def _say_idle(self) -> None:
        where = where_said()
        self._say(f"Set the spreads and the specification, then press “Compute tolerances”: "
                  f"{len(RATIOS)} inertia ratios × up to {max(SAMPLES):,} samples × 2 observers, "
                  f"run {where}.")

    def spec(self) -> dict:
        spec = {"overshoot": float(self.max_overshoot.value),
                "settling_time": float(self.max_settling.value)}
        if self.stable.value:
            spec["stable"] = True
        return spec

    def plan(self):
        """(base, spread, spec, n) of the current entries and page, checked."""
        n = self.n.value
        if isinstance(n, bool) or n not in SAMPLES:
            raise ValueError(f"Samples per R0 must be one of {SAMPLES}")
        base = self.store.state.scenario("fast")
        spread = spread_of({k: w.value for k, w in self.inputs.items()}, base.to_dict()
                           | {"torque_limit": base.torque_limit})
        if not spread:
            raise ValueError("every spread is 0: nothing varies")
        return base, spread, self.spec(), int(n)

    def compute_now(self):
        """The curve for the current entries, at once (tests, scripts)."""
        base, spread, spec, n = self.plan()
        self._where = "here, at once"
        self._done(tolerance_curve(base, spread, spec, n), None)
        return self.result

    def run(self) -> None:
        if self._job is not None:
            self.store.refuse("Compute tolerances", "a computation of this page is running or "
                              "waiting; it is shown when it is done")
            return
        try:
            base, spread, spec, n = self.plan()
        except ValueError as exc:
            self._say(f"Cannot compute: {exc}")
            return
        doc = pn.state.curdoc
        job = MapJob(doc if doc is not None and doc.session_context else None,
                     partial(self._work, base, spread, spec, n),
                     self._place, self._progress, self._done)
        # running from here on: without a session the job may be done before submit returns
        self._job, self._where = job, where_said()
        self.button.disabled, self.cancel.disabled = True, False
        self.progress.value, self.progress.visible = 0, True
        try:
            MAPS.submit(job)
        except Busy as exc:
            self._job = None
            self.button.disabled, self.cancel.disabled, self.progress.visible = False, True, False
            self._say(f"The server is busy ({exc}); please press again in a minute.")

    def _work(self, base, spread, spec, n, progress=None) -> dict:
        """The job's work (a worker thread): where it runs, then the curve."""
        client, self._where = where_work_runs()
        return tolerance_curve(base, spread, spec, n, client, progress)

    def stop(self) -> None:
        """Cancel: the job leaves the queue or stops after its current batch (a click when
        nothing runs, which the disabled button should not send, changes nothing)."""
        if self._job is None:
            self.store.refuse("Cancel", "nothing is being computed")
            return
        MAPS.cancel(self._job)
        self._job = None
        self.button.disabled, self.cancel.disabled, self.progress.visible = False, True, False
        self._say("Cancelled; nothing changed.")

    def close(self) -> None:
        """The page has closed: its job leaves the queue (or stops after its current batch)."""
        if self._job is not None:
            MAPS.cancel(self._job)
            self._job = None

    def _place(self, n) -> None:
        self._say("Computing " + getattr(self, "_where", "") + "…" if n == 0 else
                  f"Waiting for the server: {n} computation{'s' * (n > 1)} before this one.")

    def _progress(self, fraction) -> None:
        self.progress.value = int(100 * fraction)

    def _done(self, result, error) -> None:
        # the job counts as running until what it computed is shown: without a session this
        # runs on the worker thread, and whoever sees ``_job`` gone reads the drawn status
        try:
            self.button.disabled, self.cancel.disabled, self.progress.visible = False, True, False
            if error is not None:
                self._say(f"Cannot compute: {error}" if isinstance(error, ValueError) else
                          f"The computation failed ({type(error).__name__}); please report this.")
                return
            self.result = result
            self._draw()
        finally:
            self._job = None

    # -- drawing --------------------------------------------------------------------------------
    def _figures(self):
        p = figure(title="Probability of meeting the specification", height=300,
                   x_axis_type="log", y_range=(-0.02, 1.02), sizing_mode="stretch_width",
                   tools="pan,wheel_zoom,reset,save")
        h = figure(title="Distribution", height=300, sizing_mode="stretch_width",
                   tools="pan,wheel_zoom,reset,save")
        for o in OBSERVERS:
            p.line("r", "p", source=self.curve[o], color=COLORS[o], line_width=2,
                   legend_label=f"{o} observer")
            p.scatter("r", "p", source=self.curve[o], color=COLORS[o], size=7)
            p.add_layout(Whisker(source=self.curve[o], base="r", lower="lo", upper="hi",
                                 line_color=COLORS[o]))
            h.quad(left="left", right="right", bottom=0, top="count", source=self.hist[o],
                   fill_color=COLORS[o], fill_alpha=0.4, line_color=COLORS[o],
                   legend_label=f"{o} observer")
        p.xaxis.axis_label = "inertia ratio R0 (log scale); bars: 95 % Wilson interval"
        p.yaxis.axis_label = "P(spec met)"
        h.yaxis.axis_label = "samples"
        p.xaxis.ticker = FixedTicker(ticks=list(RATIOS))
        # the probability's legend below the plot (inside it covered the curves' points on a
        # phone); the histogram's at its top right, beside the bulk
        legend = p.legend[0]
        p.add_layout(legend, "below")
        legend.orientation, legend.location = "horizontal", "center"
        h.legend.location = "top_right"
        for f in (p, h):
            f.toolbar.logo = None
        return p, h

    def _draw(self) -> None:
        res = self.result
        if res is None:
            return
        with pn.io.hold():
            for o in OBSERVERS:
                ok = [(r, m) for r, m in res.items() if not isinstance(m, Exception)]
                self.curve[o].data = {"r": [r for r, _ in ok],
                                      "p": [m.probability[o] for _, m in ok],
                                      "lo": [m.interval[o][0] for _, m in ok],
                                      "hi": [m.interval[o][1] for _, m in ok]}
            at = self.at.value
            m = res.get(at)
            metric = self.metric.value
            if metric not in METRICS:
                return
            if m is None or isinstance(m, Exception):
                for o in OBSERVERS:
                    self.hist[o].data = {"left": [], "right": [], "count": []}
                self.failing.options, self.load_button.disabled = dict(NO_FAILING), True
            else:
                vals = {o: np.asarray(m.metrics[o][metric], float) for o in OBSERVERS}
                finite = np.concatenate([v[np.isfinite(v)] for v in vals.values()])
                edges = np.histogram_bin_edges(finite, bins=30) if finite.size else [0, 1]
                for o in OBSERVERS:
                    c, e = np.histogram(vals[o][np.isfinite(vals[o])], bins=edges)
                    self.hist[o].data = {"left": e[:-1], "right": e[1:], "count": c}
                self.figs[1].title.text = f"{METRICS[metric]} at R0 = {at:g} ({m.n} samples)"
                opts = {}
                for o in OBSERVERS:
                    for f in m.failed[o][:10]:
                        text = ", ".join(f"{k} = {v:.3g}" for k, v in f.items() if k != "sample")
                        opts[f"{o} #{f['sample']}: {text}"] = f"{o}:{f['sample']}"
                self.failing.options = opts or dict(NO_FAILING)
                self.load_button.disabled = not opts
            self.table.object = probability_table(res)
            parts = []
            for r, m in res.items():
                if isinstance(m, Exception):
                    parts.append(f"R0 = {r:g}: {m}")
            ps = ", ".join(f"{o} {res[at].probability[o]:.0%}" for o in OBSERVERS) \
                if not isinstance(res.get(at), Exception) else ""
            self._say(f"Done ({getattr(self, '_where', 'here')}). At R0 = {at:g}: P(spec met) "
                      f"{ps}." + (" " + "; ".join(parts) if parts else ""))

    def _failing_changed(self) -> None:
        self.load_button.disabled = ":" not in str(self.failing.value)

    def load_failing(self) -> None:
        """Load the chosen failing sample into the Compare tab (its fields and its R0)."""
        value, res = self.failing.value, self.result
        m = res.get(self.at.value) if res else None
        if not value or m is None or isinstance(m, Exception) or ":" not in str(value):
            self.store.refuse("Load into Compare", "no failing sample is chosen: nothing changed")
            return
        observer, index = str(value).split(":", 1)
        try:
            i = int(index)
            s = m.scenario(self.store.state.scenario("fast").replace(
                inertia_ratio=self.at.value), i, observer)
        except ValueError:
            self.store.refuse("Load into Compare", "that sample is not in the result")
            return
        changes = {k: getattr(s, k) for k in (*m.samples, "inertia_ratio")}
        self.load(changes, "Failing tolerance sample")

    def __panel__(self):
        return pn.Column(
            pn.pane.Markdown("Every tolerance at once: each sample draws every spread field "
                             "(uniform about the Compare tab's value, clipped to its bounds); "
                             "the probability of meeting the specification is shown against "
                             "R0 with its 95 % interval.", sizing_mode="stretch_width"),
            *pairs(*self.inputs.values(), self.max_overshoot, self.max_settling, self.n,
                   self.stable),
            pn.Row(self.button, self.cancel), self.progress,
            self.status,
            pn.pane.Bokeh(self.figs[0], sizing_mode="stretch_width"),
            self.table,
            pn.Row(self.metric, self.at, sizing_mode="stretch_width"),
            pn.pane.Bokeh(self.figs[1], sizing_mode="stretch_width"),
            self.failing, self.load_button,
            sizing_mode="stretch_width", name="tolerances")
