"""The dashboard: small views on one store, composed.

:class:`~.store.Store` holds the page's :class:`~.state.DashboardState` and what is computed
from it; every view takes the store and follows it (Panel's store-and-views pattern:
``tutorials/intermediate/structure_data_store.md``). :class:`Dashboard` only lays them out, and
builds the page in steps (:func:`.jobs.in_turns`: the frame first, then each observer's time
responses and the controls, each in its own turn of the server's event loop, so other pages
are answered in between) and a top-level tab when it is first opened.

=================  ======================================================================
view               module
=================  ======================================================================
controls           :class:`.controls.ControlsView` (``Widget.from_param`` + composites)
notice             :class:`.views.NoticeView`
header             :class:`.views.PresetView`, :class:`.views.HistoryView`,
                   :class:`.views.PageLink`, :class:`.views.BusyView`
Compare            :class:`.compare_view.CompareView` (one to three of four
                   :class:`~.compare_view.ObserverColumn`, picked by the header's
                   :class:`.controls.ColumnPicker`;
                   the animated machine: :mod:`.machine`)
Robustness map     :class:`.robustness_view.RobustnessView`
Variants           :class:`.views.VariantsView`
Theory             :func:`.theory.theory_panel`
Export / import    :class:`.views.ExportView`
Identify           :class:`.identify_view.IdentifyView` (a measurement in, a plant out)
Tolerances         :class:`.tolerance_view.ToleranceView` (Monte Carlo over tolerances)
=================  ======================================================================
"""
from __future__ import annotations

import panel as pn
from bokeh.models import Spacer

from . import theory
from .compare_view import CompareView, guarded_tabs
from .controls import ControlsView
from .identify_view import IdentifyView
from .tolerance_view import ToleranceView
from .jobs import in_turns
from .layout import FLOW_CSS, HEADER_CSS, PRESENT_CSS, drawer
from .robustness_view import RobustnessView
from .startup import COLLECTOR
from .store import Store
from .views import (BusyView, ExportView, HistoryView, NoticeView, PageLink, PresetView,
                    UploadGuard, VariantsView)

#: Widths (px) of the controls' drawer, open and folded (its title only).
DRAWER_PX, DRAWER_FOLDED_PX = 330, 150
MAIN_TABS = ("Compare", "Robustness map", "Variants", "Theory", "Export / import", "Identify",
             "Tolerances")
#: Name of the page's hidden mark model while the page is built, and once it is complete
#: (tests and benchmarks wait for it: ``Bokeh.documents[0].get_model_by_name("page_built")``).
BUILDING, BUILT = "page_building", "page_built"


class Dashboard(pn.viewable.Viewer):
    """Side-by-side fast/slow observer comparison: the views of one :class:`~.store.Store`.

    Parameters
    ----------
    store : Store, optional
        Default: a store of the default state (with ``query`` applied).
    query : str or dict, optional
        A link's query (or Bokeh's ``session_args``), applied before the first computation
        when the store is made here.
    """

    def __init__(self, store: Store | None = None, query=None, **params):
        super().__init__(**params)
        doc = pn.state.curdoc
        doc = doc if doc is not None and doc.session_context else None
        self.store = store or Store(query=query, doc=doc)
        self.controls = ControlsView(self.store)
        self.notice = NoticeView(self.store)
        self.preset = PresetView(self.store)
        self.history = HistoryView(self.store, self.preset)
        self.link = PageLink(self.store)
        self.busy = BusyView(self.store)
        self.compare = CompareView(self.store)
        self.upload = UploadGuard(self.store, doc)
        # the page-level sources travel in the document as a hidden model's tags
        # (named "page_building" until the last step of the build renames it "page_built")
        self.mark = Spacer(width=0, height=0, visible=False, name=BUILDING,
                           tags=[self.link.source, self.upload.report])
        self.carrier = pn.pane.Bokeh(self.mark, margin=0, visible=False)
        self.controls_boxes = [pn.Column(margin=0) for _ in ControlsView.SECTIONS]
        self.views = {"Compare": self.compare}
        self.boxes = {name: pn.Column(sizing_mode="stretch_width") for name in MAIN_TABS}
        self.main_tabs = guarded_tabs(pn.Tabs(
            *[(name, self.boxes[name]) for name in MAIN_TABS], sizing_mode="stretch_width"),
            self.store)
        self.main_tabs.param.watch(self._on_main_tab, "active")
        if doc is not None:
            COLLECTOR.session_started()
            pn.state.on_session_destroyed(lambda session_context: self._ended())
        # the rest of the page, a step per turn of the event loop (at once without a session)
        in_turns(doc, self.build_steps())

    def build_steps(self) -> list:
        """The steps that fill the page after its frame: the Compare tab's tables and tabs,
        each observer's time responses, then the controls, a section group at a time (each
        ~30-50 ms of Bokeh models)."""
        steps = [lambda: self._fill("Compare")]
        # (the columns in the page: the paper's two and the baselines shown by the link)
        steps += [lambda c=c: c.show_time() if c.placed else None
                  for c in self.compare.columns.values()]
        for box, names in zip(self.controls_boxes, ControlsView.SECTIONS):
            steps.append(lambda box=box, names=names: setattr(
                box, "objects", self.controls.section(*names)))
        steps.append(self._built)
        return steps

    def _built(self) -> None:
        self.mark.name = BUILT

    @property
    def state(self):
        """The page's :class:`~.state.DashboardState`."""
        return self.store.state

    @property
    def robustness(self) -> RobustnessView:
        """The robustness-map view (built on first use)."""
        return self._view("Robustness map")

    def _view(self, name: str):
        """The view of a top-level tab, built on first use."""
        if name not in self.views:
            build = {"Robustness map": lambda: RobustnessView(self.store, self._load_cell),
                     "Variants": lambda: VariantsView(self.store),
                     "Theory": theory.theory_panel,
                     "Export / import": lambda: ExportView(self.store),
                     "Identify": lambda: IdentifyView(self.store),
                     "Tolerances": lambda: ToleranceView(self.store, self._load_cell)}[name]
            self.views[name] = build()
        return self.views[name]

    def _on_main_tab(self, event) -> None:
        """Build a top-level tab when it is first opened; the Variants table is computed
        while its tab is open."""
        name = MAIN_TABS[event.new]
        with pn.io.hold():
            self._fill(name)
            self.store.variants_open = name == "Variants"

    def _load_cell(self, changes: dict, source: str = "Robustness-map cell") -> None:
        """A clicked robustness-map cell or a failing tolerance sample: load it and show it in
        the Compare tab."""
        notices = self.store.apply(changes, source=source)
        if not notices:
            self.main_tabs.active = 0

    def _fill(self, name: str) -> None:
        if not self.boxes[name].objects:
            self.boxes[name].objects = [self._view(name)]

    def page_loaded(self) -> None:
        """Call once the browser has the document (``pn.state.onload``): the URL gets the full
        query."""
        self.link.page_loaded()

    def _ended(self) -> None:
        """The session has ended: stop its work; its page is garbage for the process's next
        full collection (:class:`.startup.Collector`), which hands the heap back to the OS."""
        from tornado.ioloop import IOLoop

        self.close()
        COLLECTOR.sessions_ended(IOLoop.current())

    def close(self) -> None:
        """The page has closed: drop its waiting computations and its map."""
        self.store.close()
        for name in ("Robustness map", "Tolerances"):
            if name in self.views:
                self.views[name].close()

    def _on_presentation(self, *events) -> None:
        """Presentation mode on or off: the page's text sizes (:data:`.layout.PRESENT_CSS`)
        and the controls' drawer folded (the Compare tab follows on its own)."""
        on = self.state.presentation == "on"
        with pn.io.hold():
            self.page.stylesheets = [PRESENT_CSS] if on else []
            self.drawer.collapsed = on

    def _on_drawer(self, event) -> None:
        """A folded drawer is narrow (its title only): the tabs get the width."""
        self.drawer.width = DRAWER_FOLDED_PX if event.new else DRAWER_PX

    def __panel__(self):
        return self.page

    @property
    def page(self) -> pn.Column:
        """The page's layout (made once)."""
        if getattr(self, "_page", None) is None:
            c = self.controls.items
            header = pn.Row(pn.pane.Markdown("### twomass: fast vs slow observer",
                                             margin=(0, 10)),
                            c["view"], self.preset, self.history, c["presentation"], self.link,
                            self.busy, self.carrier, sizing_mode="stretch_width",
                            stylesheets=[HEADER_CSS])
            on = self.state.presentation == "on"
            self.drawer = drawer(*self.controls_boxes, width=DRAWER_FOLDED_PX if on else DRAWER_PX)
            self.drawer.collapsed = on
            self.drawer.param.watch(self._on_drawer, "collapsed")
            self.state.param.watch(self._on_presentation, "presentation")
            # on a narrow screen (layout.NARROW_PX) the drawer is above the tabs, full width
            body = pn.Row(self.drawer, self.main_tabs, sizing_mode="stretch_width",
                          stylesheets=[FLOW_CSS])
            self._page = pn.Column(header, self.notice, body, sizing_mode="stretch_width",
                                   stylesheets=[PRESENT_CSS] if on else [])
        return self._page
