"""A page's data store: its state, what was computed from it, and what the page says.

Panel's store-and-views pattern (Panel docs: ``tutorials/intermediate/structure_data_store.md``):
:class:`Store` holds the page's :class:`~.state.DashboardState` (1:1 with the URL) and, as
parameters the views watch, what they show of it: the Compare :attr:`~Store.results`, the
:attr:`~Store.variants` table, the :attr:`~Store.notices`, the :attr:`~Store.error` of a
combination that cannot be computed, whether a computation is :attr:`~Store.busy`, and the
values the designs use (:attr:`~Store.in_use`). The views never compute and never write each
other; the store never touches a widget.

Every way into the state ends in one check, :func:`state.settle` (cross-field repair against
the values last accepted, and the work budget):

- a widget made with ``Widget.from_param`` sets its field (the value already checked at the
  websocket and by the state's parameter); :meth:`Store._on_fields` settles the combination,
  sets back what it refuses with a notice naming the control, and computes;
- a link, a parameter file, a preset or a robustness-map cell goes through :meth:`Store.apply`,
  which settles all its values at once.
"""
from __future__ import annotations

import logging
import re
from functools import partial

import panel as pn
import param

from .compute import Results, compute_scenarios, scenarios, variants_of
from .jobs import Latest
from .state import FIELDS, PAGE_KEYS, DashboardState, parse_query, run_steps, same, settle

log = logging.getLogger("twomass.app")

#: Most states the page's undo history keeps (the oldest go first).
HISTORY_MAX = 100

#: Integration steps per simulation up to which a Compare update runs at once on the event loop
#: (the three runs then take a few ms); heavier ones run on a worker thread (:mod:`.jobs`).
LIGHT_STEPS = 20_000


class Store(param.Parameterized):
    """The state of one page and everything computed from it.

    Parameters
    ----------
    state : DashboardState, optional
    query : str or dict, optional
        A link's query (or Bokeh's ``session_args``), applied before the first computation.
    doc : bokeh.document.Document, optional
        The page's document in a server session: heavy computations then run off its event
        loop (:class:`~.jobs.Latest`); without one everything is computed at once.
    """

    results = param.ClassSelector(class_=Results, default=None, allow_None=True, doc="""
        The Compare data of the fields in :attr:`computed` (None until the first result).""")
    computed = param.Dict(default=None, allow_None=True, doc="""
        The fields the last Compare computation was for (its result or its error).""")
    error = param.String(default="", doc="""
        Why the fields in :attr:`computed` cannot be computed ('' when they could).""")
    notices = param.List(default=[], item_type=str, doc="""
        What the last change could not take as given, each naming its source.""")
    busy = param.Boolean(default=False, doc="A computation of this page is running.")
    variants_open = param.Boolean(default=False, doc="""
        The Variants table is on screen (it is computed only then).""")
    variants = param.Parameter(default=None, doc="""
        The Variants table of the fields in :attr:`variants_for` (dict), or the ValueError.""")
    variants_for = param.Dict(default=None, allow_None=True)
    in_use = param.Dict(default={}, doc="""
        Values the designs use where the state leaves them to the design (slow_r, fast_H).""")
    measurement = param.Parameter(default=None, doc="""
        The loaded measurement's :class:`twomass.Identification` (None: none). The page's, not
        the link's: "Use this plant" puts its parameters into the state.""")
    can_undo = param.Boolean(default=False, doc="An earlier state is in the history.")
    can_redo = param.Boolean(default=False, doc="An undone state can be redone.")

    def __init__(self, state: DashboardState | None = None, query=None, doc=None, **params):
        super().__init__(**params)
        self.state = state or DashboardState()
        self.jobs = Latest(doc)
        self._applying = False
        self._accepted = self.fields()
        if query:
            self.load_query(query)
        # the undo history: accepted field sets, oldest first; the link's state is the first
        self._history, self._pos, self._traveling = [self.fields()], 0, False
        self.state.param.watch(self._on_fields, list(FIELDS))
        self.param.watch(lambda event: self.compute(), "variants_open")
        self._show_in_use()
        # the first data go with the page (its document is built from them; the step budget
        # bounds the work): a result handed back later would patch a page not yet attached
        self.compute(at_once=True)

    def fields(self) -> dict:
        """The state's Scenario fields."""
        return {k: getattr(self.state, k) for k in FIELDS}

    # -- the ways in -------------------------------------------------------------------------
    def load_query(self, query) -> list[str]:
        """Apply a URL query field by field; returns (and shows) the notices."""
        return self.apply(*parse_query(query), source="In the link")

    def apply(self, values: dict, notices=(), source: str = "In the link") -> list[str]:
        """Set values from a link, a file, a preset or a map cell, settled all at once.

        Parameters
        ----------
        values : dict
            Field (or a page key: ``view``, ``annotations``) -> value, each valid on its own
            (:func:`state.parse_query`, :func:`exports.params_from_json`,
            :func:`state.check_value`); fields not given keep their values.
        notices : sequence of str
            What the caller could not use (already prefixed with ``source``, or not: see
            ``source``).
        source : str
            Prefix of every notice (``"In the link"``, ``"In the file 'x.json'"``, ``"Preset
            '...'"``); the caller's notices get it too when they do not start with it.

        Returns
        -------
        list of str
            Every notice, shown in the page.
        """
        current = self.fields()
        given = {k: v for k, v in values.items() if k in FIELDS}
        settled, refused = settle({**current, **given}, current, source)
        notices = [n if n.startswith(source) else f"{source}: {n}" for n in notices] + refused
        changed = {k: v for k, v in settled.items() if not same(v, current[k])}
        for key in PAGE_KEYS:                     # what only the page shows: nothing to settle
            if key in values and values[key] != getattr(self.state, key):
                changed[key] = values[key]
        with pn.io.hold():
            self._set(changed)
            if changed.keys() - set(PAGE_KEYS) or notices:  # (a value sent back: keep them)
                self._accept(notices)
        return notices

    # -- undo, redo, reset -------------------------------------------------------------------
    def _record(self) -> None:
        """The accepted fields join the history (after the current place: a redo is lost)."""
        if not hasattr(self, "_history") or self._traveling:   # (the link, before it starts)
            return
        now = self.fields()
        if all(same(now[k], v) for k, v in self._history[self._pos].items()):
            return
        del self._history[self._pos + 1:]
        self._history.append(now)
        del self._history[:-HISTORY_MAX]
        self._pos = len(self._history) - 1
        self._show_history()

    def _show_history(self) -> None:
        self.param.update(can_undo=self._pos > 0, can_redo=self._pos < len(self._history) - 1)

    def undo(self) -> list[str]:
        """Back to the state before the last accepted change (when there is none: a notice,
        and nothing changes)."""
        return self._travel(-1, "Undo")

    def redo(self) -> list[str]:
        """Forward to the state the last undo left (when there is none: a notice, and nothing
        changes)."""
        return self._travel(+1, "Redo")

    def _travel(self, step: int, source: str) -> list[str]:
        k = self._pos + step
        if not 0 <= k < len(self._history):     # a click the disabled button should not send
            self.refuse(source, "there is no state to go to: nothing was changed"
                        if step < 0 else "there is no undone state: nothing was changed")
            return list(self.notices)
        self._pos, self._traveling = k, True
        try:
            notices = self.apply(self._history[k], source=source)
        finally:
            self._traveling = False
        self._show_history()
        return notices

    def reset(self, values: dict | None = None, source: str = "Reset") -> list[str]:
        """Every field back to ``values`` (default: the defaults); undone like any change."""
        defaults = DashboardState()
        return self.apply(values if values is not None else
                          {k: getattr(defaults, k) for k in FIELDS}, source=source)

    def set_measurement(self, fit) -> None:
        """Load an identified measurement (a :class:`twomass.Identification`), or None to
        clear it; the notices shown go (a new measurement is a new change)."""
        import twomass as tm

        if fit is not None and not isinstance(fit, tm.Identification):
            raise TypeError(f"a measurement is a twomass.Identification, not {type(fit).__name__}")
        with pn.io.hold():
            self.say([])
            self.measurement = fit

    def refuse(self, source: str, message: str) -> None:
        """A notice for a value that was not taken (refused at the websocket, or by a control)."""
        self.say([f"{source}: {message}"])

    def _on_fields(self, *events) -> None:
        """A widget set fields: settle them against the values last accepted, then compute."""
        if self._applying:               # apply() settled them itself
            return
        source = self.state.param[events[0].name].label
        proposed = self.fields()
        settled, notices = settle(proposed, self._accepted, source)
        with pn.io.hold():
            self._set({k: v for k, v in settled.items() if not same(v, proposed[k])})
            self._accept(notices)

    def _set(self, changes: dict) -> None:
        if changes:
            self._applying = True
            try:
                self.state.param.update(**changes)
            finally:
                self._applying = False

    def _accept(self, notices: list[str]) -> None:
        self._accepted = self.fields()
        self._record()
        self.say(notices)
        self._show_in_use()
        self.compute()

    def say(self, notices: list[str]) -> None:
        """Show these notices (and log them), in place of the ones shown."""
        for n in notices:
            log.info("notice: %s", re.sub(r"[^\x20-\x7e]", "?", n)[:300])
        self.notices = list(notices)

    def _show_in_use(self) -> None:
        try:
            s = self.state.scenario("fast")
            in_use = {"slow_r": s.design("slow").r, "fast_H": s.design("fast").H}
        except ValueError:
            in_use = {}
        if in_use != self.in_use:
            self.in_use = in_use

    # -- computing ---------------------------------------------------------------------------
    def compute(self, at_once: bool = False) -> None:
        """Compute what the page lacks for the current fields: the Compare data, and the
        Variants table while it is open (:mod:`.jobs`: off the event loop in a server session,
        one computation at a time per page; light Compare updates and ``at_once`` run here)."""
        key = self.fields()
        want_compare = key != self.computed
        want_variants = self.variants_open and key != self.variants_for
        if not (want_compare or want_variants):
            return
        try:
            scen = scenarios(self.state)
        except ValueError as exc:      # a state that no way into it lets through
            self._show_results(key, exc)
            return
        if want_compare and not want_variants and (at_once or run_steps(key) <= LIGHT_STEPS):
            self._show_results(key, _attempt(compute_scenarios, scen))
            return

        def work():
            return {"compare": _attempt(compute_scenarios, scen) if want_compare else None,
                    "variants": _attempt(variants_of, scen) if want_variants else None}

        self.jobs.submit(work, partial(self._computed_now, key))
        self.busy = self.jobs.busy

    def _computed_now(self, key, out, error) -> None:
        """A computation's result, on the event loop: shown if it is still the current state."""
        self.busy = self.jobs.busy
        if error is not None:       # a defect, not an input: log it, say so, keep the data
            log.error("computation failed", exc_info=error)
            self.say([f"The computation failed ({type(error).__name__}); the page shows "
                       "the last result. Please report this with the link."])
            return
        if key != self.fields():    # the state moved on meanwhile: compute that one
            self.compute()
            return
        with pn.io.hold():
            if out["compare"] is not None:
                self._show_results(key, out["compare"])
            if out["variants"] is not None:
                self.param.update(variants=out["variants"], variants_for=key)

    def _show_results(self, key, res) -> None:
        """Publish a Compare result (Results) or the reason there is none (ValueError)."""
        with pn.io.hold():
            if isinstance(res, ValueError):   # invalid combination: keep the last data, say why
                self.param.update(computed=key, error=str(res))
            else:
                self.param.update(computed=key, error="", results=res)

    def results_of_state(self) -> Results | None:
        """The Results of the current fields, or None (not computed yet, or no valid result)."""
        return None if self.error or self.computed != self.fields() else self.results

    def close(self) -> None:
        """The page has closed: drop its waiting computations."""
        self.jobs.close()


def _attempt(fn, *args):
    """``fn(*args)``, or the ValueError it raised (an input the computation refuses)."""
    try:
        return fn(*args)
    except ValueError as exc:
        return exc

