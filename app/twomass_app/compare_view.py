"""The Compare tab: per observer a gains table and five tabs of figures, side by side, and
which observer does better (a line above them, a table with the reasons below); above them the
paper's figures to follow (:mod:`.guide`), the A/B pin (:mod:`.pin`) and the switch and player
of the animated machine (:mod:`.machine`, drawn above each observer's time responses).

Each view takes the store and follows it (Panel's store-and-views pattern): a new result
(``Store.results``) is assigned to the sources in place, inside ``pn.io.hold()``, so the page
gets it in one message. Only what is on screen is sent: a tab's figures are built when the tab
is first shown, and its data is sent when it is shown after a change.
"""
from __future__ import annotations

import panel as pn

from .compat import guard_client_changes, skip_server_debounce
from .compute import OBSERVERS, PAPER
from .controls import plain, refusal
from .figures import GROUPS, ObserverFigures, RangeFitter, legend_html, shared_ranges
from .guide import GuideView
from .identify_view import bode_of, measured_margin_rows
from .state import view_columns
from .layout import (COLUMNS_CSS, FIRST_LAST_CSS, FLOW_CSS, FOCUS_CSS, PLOTS_FIRST_CSS, PRESENT_ORDER_CSS,
                     STICKY_CSS, TABS_WRAP_CSS, TOUCH_CSS, WRAP_CSS, touch)
from .machine import Machine, Player
from .pin import PinView
from .tables import (annotation_html, comparison_html, comparison_summary, gains_html,
                     gains_rows, missing_html, stability_html, table_pane)

#: The machine switch's labels (``state.machine``).
MACHINE_OPTIONS = {"machine hidden": "off", "show the machine (animated)": "on"}
SUB_TABS = ("Time responses", "Frequency responses", "Poles", "Coefficient diagram", "Stability")


def guarded_tabs(tabs, store, label="Tabs"):
    """``tabs`` refusing an index out of range from the browser (a notice names ``label``),
    handling a switch at once (not after Panel's 50 ms), with touch-sized headers on a phone."""
    tabs.stylesheets = [*tabs.stylesheets, TABS_WRAP_CSS]
    return guard_client_changes(skip_server_debounce(touch(tabs)), lambda prop, raw: store.refuse(
        label, refusal(prop, raw, f"is not a tab (0 to {len(tabs) - 1})")))


class GainsView(pn.viewable.Viewer):
    """The gains, metrics and verdict table of one observer."""

    def __init__(self, store, observer: str, **params):
        super().__init__(**params)
        self.store, self.observer = store, observer
        self.pane = table_pane(name=f"gains_{observer}")
        store.param.watch(lambda event: self._show(store.results), ["results", "measurement"])
        self._show(store.results)

    def _show(self, res) -> None:
        if res is None:
            return
        o = self.observer
        if o not in res.gains:              # a notch the sampled controller cannot place
            self.pane.object = missing_html(o, res.missing.get(o, "not computed"))
            return
        rows = gains_rows(res.gains[o], res.metrics[o], res.metrics["pi"], res.verdict[o],
                          res.notes[o])
        fit = self.store.measurement
        if fit is not None and self.store.results_of_state() is res:
            # next to the model's margins (after its last margin row)
            at = max((k + 1 for k, r in enumerate(rows) if "margin" in r[0] or "Nyquist" in r[0]),
                     default=len(rows))
            rows[at:at] = measured_margin_rows(fit, self.store.state.scenario(o), o)
        self.pane.object = gains_html(o, rows)

    def __panel__(self):
        return self.pane


class VerdictView(pn.viewable.Viewer):
    """Which observer does better here: a line above the plots, a table with the reasons below
    (``Results.comparison``, ``Results.reasons``; computed with every result, never canned)."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.summary = table_pane(name="verdict_summary")
        self.table = table_pane(name="verdict_table")
        self.card = pn.Card(self.table, title="Which observer does better, metric by metric",
                            collapsed=store.state.presentation == "on", name="verdict_card",
                            sizing_mode="stretch_width", stylesheets=[TOUCH_CSS, FOCUS_CSS])
        store.param.watch(lambda event: self._show(event.new), "results")
        self._show(store.results)

    def _show(self, res) -> None:
        if res is None or not res.comparison:
            return
        self.summary.object = comparison_summary(res.comparison)
        self.table.object = comparison_html(res.comparison, res.reasons)

    def __panel__(self):
        return self.card


class ObserverColumn(pn.viewable.Viewer):
    """One observer's gains table and tabs of figures.

    The figures join the page with :meth:`show_time` (the page is built in steps).

    Parameters
    ----------
    store : Store
    observer : {"fast", "slow"}
    ranges : dict
        Ranges shared with the other column (``figures.shared_ranges``).
    """

    def __init__(self, store, observer: str, ranges: dict, **params):
        super().__init__(**params)
        self.store, self.observer = store, observer
        self.figs = ObserverFigures(observer, ranges)
        self.gains = GainsView(store, observer)
        self.boxes = {g: pn.Column(sizing_mode="stretch_width") for g in GROUPS}
        self.tabs = guarded_tabs(pn.Tabs(*[(name, self.boxes[g]) for name, g in
                                           zip(SUB_TABS, GROUPS)], sizing_mode="stretch_width"),
                                 store, f"Tabs of the {observer} observer")
        # the speed plot's annotations in words, below it (shown while they are on)
        self.caption = table_pane(name=f"annotations_{observer}",
                                  visible=store.state.annotations == "on")
        self.figs.show_annotations = store.state.annotations == "on"   # then by annotate()
        self.stability_text = table_pane(name=f"stability_{observer}")
        self._pending = set(GROUPS)         # groups whose data is not sent yet
        self.ready = False                  # the time responses are not in the page yet
        self.machine = None                 # its animated machine (.machine.Machine), once shown
        self.placed = False                 # in the page (a baseline's: once first shown)
        self._time_parts = None             # the time tab's legends and figures, once built
        presenting = store.state.presentation == "on"
        self.figs.presenting = presenting                     # then by present()
        # the table folds (folded in presentation mode)
        self.gains_card = pn.Card(self.gains, title="Gains, margins and metrics",
                                  collapsed=presenting, sizing_mode="stretch_width",
                                  name=f"gains_card_{observer}", stylesheets=[TOUCH_CSS, FOCUS_CSS])
        self.layout = pn.Column(self.gains_card, self.tabs, sizing_mode="stretch_width",
                                visible=self.shown, stylesheets=[PLOTS_FIRST_CSS])

    @property
    def shown(self) -> bool:
        """The column is on screen (the view switch: one to three columns)."""
        return self.observer in view_columns(self.store.state.view)

    def show_time(self) -> None:
        """Put the time responses into the page, with their data (a step of the page's build:
        :func:`~.jobs.in_turns`); until then the column keeps its data back."""
        self.ready = True
        self.build("time")
        self.push()

    def build(self, group: str) -> None:
        """Put a group's figures into its tab (built on first show: a small first document)."""
        box = self.boxes[group]
        if not box.objects:
            if group == "time":
                self._time_parts = [x for fig in self.figs.figures(group)
                                    for x in _with_legend(fig)]
                self.arrange_time()
                return
            parts = [x for fig in self.figs.figures(group) for x in _with_legend(fig)]
            if group == "stability":            # the plots, then what they say
                parts.append(self.stability_text)
            box.objects = parts

    def arrange_time(self) -> None:
        """The time tab's parts in order: the machine (once built), the speeds' legend and
        plot, the torques' legend and plot, and the annotations' words below the speeds (below
        the torques in presentation mode)."""
        if self._time_parts is None:
            return                              # (not built yet: build() arranges it)
        parts = list(self._time_parts)
        parts.insert(4 if self.figs.presenting else 2, self.caption)
        if self.machine is not None:
            parts.insert(0, self.machine.layout)
        self.boxes["time"].objects = parts

    def new_results(self) -> None:
        """All data are out of date: send what is on screen."""
        self._pending = set(GROUPS)
        self.push()

    def push(self) -> None:
        """Send the groups on screen whose data is not sent yet (a hidden column's wait until
        it is shown; the paper's two observers' time responses always, for the machine and
        the verdict's plots)."""
        res = self.store.results
        if res is not None and self.tabs.visible != (self.observer in res.time):
            self.tabs.visible = self.observer in res.time     # no plots of another state's
        if res is None or not self.ready or self.observer not in res.time:
            return
        always = {"time"} if self.observer in PAPER else set()
        shown = always | ({"time", GROUPS[self.tabs.active]} if self.shown else set())
        groups = self._pending & shown
        for g in groups:
            self.build(g)
        if groups:
            self.figs.update(res, groups)
            self._pending -= groups
        o = self.observer
        if "time" in groups and o in res.annotations:
            self.caption.object = annotation_html(o, res.annotations[o])
        if "time" in groups and self.machine is not None and self.store.state.machine == "on":
            self.machine.update(res)
        if "stability" in groups and o in res.stability:
            self.stability_text.object = stability_html(o, res.stability[o])

    def present(self, on: bool) -> None:
        """Presentation mode on or off: the figures' fonts and heights, the table folded, the
        annotations' words below the torque plot (call inside ``pn.io.hold()``)."""
        self.figs.present(on)
        self.gains_card.collapsed = on
        self.arrange_time()

    def annotate(self) -> None:
        """The annotations switched on or off (nothing is recomputed)."""
        on = self.store.state.annotations == "on"
        with pn.io.hold():
            self.caption.visible = on
            self.figs.annotate(on)

    def __panel__(self):
        return self.layout


class CompareView(pn.viewable.Viewer):
    """One to three columns side by side (the fast and the slow observer, PI + notch, plain
    PI); all show the same tab, and zoom together; above them the paper's figures to follow
    (:class:`~.guide.GuideView`) and the verdict (fast against slow).

    The view switch (``state.view``) only shows or hides a column (a baseline's joins the page
    when first shown): nothing is recomputed.
    """

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        ranges = shared_ranges()
        self.ranges = RangeFitter(ranges)
        self.columns = {o: ObserverColumn(store, o, ranges) for o in OBSERVERS}
        self.verdict = VerdictView(store)
        self.guide = GuideView(store)
        self.pin = PinView(store, {o: c.figs for o, c in self.columns.items()})
        self.player = None              # the machines' player (.machine.Player), once shown
        self.machine_switch = touch(plain(store, "machine", options=MACHINE_OPTIONS))
        self.machine_bar = pn.Row(self.machine_switch, sizing_mode="stretch_width",
                                  stylesheets=self._bar_css(), name="machine_bar")
        for column in self.columns.values():
            column.tabs.param.watch(self._on_tab, "active")
        store.param.watch(self._on_results, "results")
        store.param.watch(self._on_measurement, "measurement")
        store.state.param.watch(self._on_view, "view")
        store.state.param.watch(self._on_annotations, "annotations")
        store.state.param.watch(self._on_presentation, "presentation")
        store.state.param.watch(self._on_machine, "machine")
        store.state.param.watch(self._on_pin, "pin")       # (after the pin view's watcher)
        if store.results is not None:
            self._on_results()
        if store.state.machine == "on":
            self._on_machine()

    @property
    def figs(self) -> dict:
        """Observer -> its :class:`~.figures.ObserverFigures`."""
        return {o: c.figs for o, c in self.columns.items()}

    def _fit(self) -> None:
        """The shared time ranges fit the columns shown (and the pinned run's lines there)."""
        self.ranges.fit(self.store.results, self.pin.results, view_columns(self.store.state.view))

    def _on_results(self, *events) -> None:
        with pn.io.hold():
            self._fit()
            if self.player is not None and self.store.state.machine == "on":
                self.player.update(self.store.results)
            for column in self.columns.values():
                column.new_results()

    def _on_measurement(self, *events) -> None:
        """A measurement loaded or cleared (the Identify tab): every column's plant Bode plot
        overlays it (its data is a few hundred points: sent to every column at once)."""
        fit = self.store.measurement
        data = {"w": [], "db": [], "deg": []}
        if fit is not None:
            b = bode_of(fit.measured)
            data = {k: b[k] for k in data}
        with pn.io.hold():
            for column in self.columns.values():
                column.figs.measured.data = dict(data)

    def _on_pin(self, *events) -> None:
        """A run pinned or unpinned: the time ranges fit both runs (or the current one)."""
        if self.store.results is not None:
            with pn.io.hold():
                self._fit()

    def _on_machine(self, *events) -> None:
        """The machine shown or hidden: built the first time (every column's drawing, the
        player, the cursors on their time plots), then only shown or hidden."""
        on = self.store.state.machine == "on"
        res = self.store.results
        with pn.io.hold():
            if on and self.player is None:
                machines = {o: Machine(o) for o in self.columns}
                self.player = Player(machines, self.figs, self.store.jobs.doc)
                # (a Bokeh pane hidden once stays hidden in Panel 1.9: the row is hidden)
                self.player_row = pn.Row(*[pn.pane.Bokeh(w, margin=0, sizing_mode=w.sizing_mode)
                                           for w in self.player.widgets],
                                         sizing_mode="stretch_width", stylesheets=[WRAP_CSS])
                self.machine_bar.objects = [self.machine_switch, self.player_row]
                for o, column in self.columns.items():
                    column.machine = machines[o]
                    column.arrange_time()
            self.machine_bar.stylesheets = self._bar_css()
            if self.player is None:
                return
            self._show_player()
            for column in self.columns.values():
                column.machine.layout.visible = on
                if on and res is not None:
                    column.machine.update(res)
            if on and res is not None:
                self.player.update(res)

    def _bar_css(self) -> list:
        """The machine's bar wraps on a phone; it stays at the window's top while the machine
        is shown (its cursor is on the plots below), and scrolls away with the page when not."""
        return [WRAP_CSS] + ([STICKY_CSS] if self.store.state.machine == "on" else [])

    def _show_player(self) -> None:
        """The player is shown with the machine, while the time responses are (its cursor
        is on them)."""
        if self.player is not None:
            tab = next(iter(self.columns.values())).tabs.active
            self.player_row.visible = self.store.state.machine == "on" and tab == 0

    def _on_tab(self, event) -> None:
        """Both columns show the same tab; its data is sent now if it changed while hidden.

        Followed on the server, not with ``jslink``: a Panel link makes Panel walk the whole
        document for links on every later layout change.
        """
        with pn.io.hold():
            for column in self.columns.values():
                if column.tabs.active != event.new:   # (param.trigger fires even an equal value)
                    column.tabs.active = event.new
                column.push()
            self._show_player()

    def _on_annotations(self, *events) -> None:
        for column in self.columns.values():
            column.annotate()

    def _on_presentation(self, *events) -> None:
        on = self.store.state.presentation == "on"
        with pn.io.hold():
            for column in self.columns.values():
                column.present(on)
            self.verdict.card.collapsed = on
            self.panel.stylesheets = [FIRST_LAST_CSS] + ([PRESENT_ORDER_CSS] if on else [])

    def _on_view(self, *events) -> None:
        with pn.io.hold():
            self._place()
            if self.store.results is not None:
                self._fit()
            for column in self.columns.values():
                column.layout.visible = column.shown
                if column.shown and not column.ready and self.columns["fast"].ready:
                    column.show_time()              # a baseline's column, shown the first time
                column.push()

    def _place(self) -> None:
        """The row holds the paper's two columns and every column shown so far, in order (a
        baseline's column joins the page when it is first shown: a small first document)."""
        if getattr(self, "_row", None) is None:
            return
        want = [c for o, c in self.columns.items() if o in PAPER or c.shown or c.placed]
        if list(self._row.objects) != want:
            for c in want:
                c.placed = True
            self._row.objects = want

    def __panel__(self):
        # the paper guide, then the observers side by side (one above the other on a narrow
        # screen, where the guide goes last) between the verdict's line and its table
        return self.panel

    @property
    def panel(self) -> pn.Column:
        """The tab's layout (made once)."""
        if getattr(self, "_panel", None) is None:
            on = self.store.state.presentation == "on"
            self._row = pn.Row(sizing_mode="stretch_width", stylesheets=[COLUMNS_CSS, FLOW_CSS])
            self._place()
            self._panel = pn.Column(
                self.guide, self.pin, self.verdict.summary, self.machine_bar, self._row,
                self.verdict, sizing_mode="stretch_width",
                stylesheets=[FIRST_LAST_CSS] + ([PRESENT_ORDER_CSS] if on else []))
        return self._panel


def _with_legend(fig):
    legend = legend_html(fig)
    if "<svg" not in legend:       # no named lines (the pole map keeps its Bokeh legend)
        return [fig]
    return [pn.pane.HTML(legend, margin=(0, 10, 0, 50)), fig]
