"""Follow the paper figure by figure: a selector, previous / next, and the figure's caption.

Choosing a figure (:data:`.paper_figures.FIGURES`) applies its state at once, as a preset
does (the defaults, its inertia ratio, its observer shown alone) and keeps ``figure`` in the
link. A link that names a figure with other fields keeps those fields: the caption then lists
what differs from the figure, next to a button that goes back to it.
"""
from __future__ import annotations

import html

import panel as pn

from .compat import guard_client_changes, skip_server_debounce
from .controls import refusal
from .layout import WRAP_CSS, touch
from .paper_figures import BY_KEY, FIGURES, KEYS, facts
from .state import FIELDS, DashboardState, field_text, same, value_text
from .views import DEFAULTS, show_quietly

#: Select option label -> URL value.
OPTIONS = {"— none —": "none", **{f.title: f.key for f in FIGURES}}

_CSS = """
.tm-guide { background: #eef5fb; border-left: 4px solid #0072b5; color: #1a1a1a;
            padding: 6px 12px; font-size: var(--tm-text-font, 14px); line-height: 1.45; }
.tm-guide h3 { font-size: var(--tm-title-font, 15px); margin: 2px 0 4px; }
.tm-guide p { margin: 3px 0; }
.tm-guide .tm-here { font-variant-numeric: tabular-nums; }
.tm-guide .tm-changed { color: #6b3d00; }
"""


def figure_values(key: str) -> dict:
    """Every field and the view of a paper figure's state: the dashboard's defaults (the
    paper's Fig. 13 setting) with the figure's inertia ratio, its observer shown alone."""
    f = BY_KEY[key]
    return {**DEFAULTS, "inertia_ratio": f.inertia_ratio, "view": f.observer}


def differences(key: str, state) -> list[str]:
    """What the state shows that the figure does not: 'label: now (figure: then)'."""
    want = figure_values(key)
    out = []
    for name in FIELDS + ("view",):
        now = getattr(state, name)
        if not same(now, want[name]):
            label = DashboardState.param[name].label
            out.append(f"{label} {field_text(name, now)} (figure: "
                       f"{field_text(name, want[name])})")
    return out


class GuideView(pn.viewable.Viewer):
    """The paper's figures as guided presets: choose one, step with ‹ Previous / Next ›,
    read its caption (what to look at, with the current numbers)."""

    def __init__(self, store, **params):
        super().__init__(**params)
        self.store = store
        state = store.state
        self.select = touch(pn.widgets.Select(
            label="Follow the paper", options=OPTIONS, value=state.figure, width=300))
        guard_client_changes(skip_server_debounce(self.select), lambda prop, raw: store.refuse(
            "Follow the paper", refusal(prop, raw, "is not a figure of the paper")))
        self.buttons = {name: skip_server_debounce(touch(pn.widgets.Button(
            label=name, width=110, margin=(22, 4, 5, 4)))) for name in
            ("‹ Previous", "Next ›", "Back to the figure")}
        self.buttons["‹ Previous"].on_click(lambda event: self._step(-1, "‹ Previous"))
        self.buttons["Next ›"].on_click(lambda event: self._step(+1, "Next ›"))
        self.buttons["Back to the figure"].on_click(lambda event: self._back())
        self.caption = pn.pane.HTML("", disable_math=True, stylesheets=[_CSS], visible=False,
                                    sizing_mode="stretch_width", name="paper_figure_caption")
        self._showing = False
        self.select.param.watch(self._chosen, "value")
        state.param.watch(lambda *events: self._show(), list(FIELDS) + ["view", "figure"])
        store.param.watch(lambda *events: self._show(), "results")
        self._show()

    # -- the ways in ------------------------------------------------------------------------
    def _chosen(self, event) -> None:
        if self._showing:
            return
        if event.new in KEYS:
            self._choose(event.new)
        else:                                   # (guard_client_changes refuses these first)
            self.store.refuse("Follow the paper", f"{value_text(event.new)} is not a figure")
            self._show()

    def _choose(self, key: str) -> None:
        """Show a figure: its state at once (one undo step), or no figure."""
        if key == "none":
            self.store.apply({"figure": "none"}, source="Follow the paper")
        elif key not in BY_KEY:
            self.store.refuse("Follow the paper", f"{value_text(key)} is not a figure")
        else:
            self.store.apply({**figure_values(key), "figure": key},
                             source=f"Paper figure {BY_KEY[key].title.split(':')[0]}")
        self._show()

    def _step(self, step: int, label: str) -> None:
        """The previous or the next figure (from none: the first)."""
        order = [f.key for f in FIGURES]
        now = self.store.state.figure
        i = order.index(now) + step if now in order else (0 if step > 0 else -1)
        if not 0 <= i < len(order):             # a click the disabled button should not send
            self.store.refuse(label, "there is no figure " + (
                "before this one" if i < 0 else "after the last") + ": nothing was changed")
            return
        self._choose(order[i])

    def _back(self) -> None:
        key = self.store.state.figure
        if key not in BY_KEY:                   # a click the hidden button should not send
            self.store.refuse("Back to the figure", "no figure is followed: nothing was changed")
            return
        self._choose(key)

    # -- what it shows ----------------------------------------------------------------------
    def _show(self) -> None:
        key = self.store.state.figure
        order = [f.key for f in FIGURES]
        with pn.io.hold():
            show_quietly(self, self.select, key)
            self.buttons["‹ Previous"].disabled = key not in order[1:]
            self.buttons["Next ›"].disabled = key == order[-1]
            changed = differences(key, self.store.state) if key in BY_KEY else []
            self.buttons["Back to the figure"].visible = bool(changed)
            text = self.html(key, changed)
            if self.caption.object != text:
                self.caption.object = text
            self.caption.visible = bool(text)

    def html(self, key: str, changed=()) -> str:
        """The caption of a figure ('' for none): ``<div role="note" data-guide="<key>">``."""
        if key not in BY_KEY:
            return ""
        f, e, res = BY_KEY[key], html.escape, self.store.results
        here = facts(f, res) if res is not None else ""
        parts = [f"<h3>{e(f.title)}</h3>", f"<p>{e(f.look)}</p>"]
        if here:
            parts.append(f'<p class="tm-here">{e(here)}</p>')
        if changed:
            parts.append('<p class="tm-changed">changed since the figure: '
                         + e("; ".join(changed)) + "</p>")
        return (f'<div class="tm-guide" role="note" data-guide="{e(key)}">'
                + "".join(parts) + "</div>")

    def __panel__(self):
        return pn.Column(pn.Row(self.select, *self.buttons.values(), margin=0,
                                stylesheets=[WRAP_CSS]),
                         self.caption, sizing_mode="stretch_width", margin=0)
