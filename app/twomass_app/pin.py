"""A/B: pin the current run ("A"); it stays on the plots, faint, while the parameters change.

The pinned run is a page key of the state (``?pin=<query>``, :func:`.state.parse_pin`): a
link sends "A vs B". Its results are computed once per pin (``compute.compute_scenarios``) and
drawn as faint grey lines under the current ones (ω_L and T_M, the observed plant's magnitude,
ω_ref → ω_L); a line above the plots lists the parameters that differ.
"""
from __future__ import annotations

import html

import panel as pn

from .compat import skip_server_debounce
from .compute import column_scenarios, compute_scenarios
from .layout import FOCUS_CSS, WRAP_CSS, touch
from .state import FIELDS, DashboardState, field_text, parse_pin, pin_query, same

_CSS = """
.tm-pin { color: #1a1a1a; font-size: var(--tm-text-font, 13px); margin: 2px 0; }
.tm-pin .tm-swatch { display: inline-block; width: 26px; height: 4px; background: #7a7a7a;
                     opacity: 0.6; vertical-align: middle; margin-right: 4px; }
"""


def pin_differences(pinned: dict, now: dict) -> list[str]:
    """The fields where the pinned run and the current one differ: 'label A → now'."""
    out = []
    for name in FIELDS:
        if not same(pinned[name], now[name]):
            label = DashboardState.param[name].label
            out.append(f"{label} {field_text(name, pinned[name])} → "
                       f"{field_text(name, now[name])}")
    return out


class PinView(pn.viewable.Viewer):
    """"Pin this run (A)", "Unpin", and what differs between A and the current run.

    Parameters
    ----------
    store : Store
    figures : dict
        Observer -> its :class:`~.figures.ObserverFigures` (their ``pin`` draws the run).
    """

    def __init__(self, store, figures: dict, **params):
        super().__init__(**params)
        self.store, self.figures = store, figures
        self.buttons = {name: skip_server_debounce(touch(pn.widgets.Button(
            label=name, width=width, margin=(5, 4)))) for name, width in
            (("Pin this run (A)", 150), ("Unpin", 80))}
        self.buttons["Pin this run (A)"].on_click(lambda event: self._pin())
        self.buttons["Unpin"].on_click(lambda event: self._unpin())
        self.text = pn.pane.HTML("", disable_math=True, stylesheets=[_CSS],
                                 sizing_mode="stretch_width", margin=(5, 10))
        self.fields = None               # the pinned run's fields, None when nothing is pinned
        self.results = None
        store.state.param.watch(lambda *events: self._on_pin(), "pin")
        store.state.param.watch(lambda *events: self._show(), list(FIELDS))
        self._on_pin()

    def _pin(self) -> None:
        self.store.apply({"pin": pin_query(self.store.fields())}, source="Pin this run (A)")

    def _unpin(self) -> None:
        if not self.store.state.pin:           # a click the disabled button should not send
            self.store.refuse("Unpin", "nothing is pinned: nothing was changed")
            return
        self.store.apply({"pin": ""}, source="Unpin")

    def _on_pin(self) -> None:
        """The pin changed: compute the pinned run (once) and draw it."""
        text = self.store.state.pin
        fields, _ = parse_pin(text) if text else (None, None)
        self.fields = fields
        self.results = None if fields is None else compute_scenarios(column_scenarios(fields))
        with pn.io.hold():
            for figs in self.figures.values():
                figs.pin(self.results)
            self._show()

    def _show(self) -> None:
        pinned = self.fields is not None
        self.buttons["Unpin"].disabled = not pinned
        if not pinned:
            text = ""
        else:
            diff = pin_differences(self.fields, self.store.fields())
            what = ("; ".join(diff) if diff else "the same parameters as now")
            text = (f'<p class="tm-pin" data-pin="on"><span class="tm-swatch"></span>'
                    f'<b>A</b> (pinned, faint grey) vs now: {html.escape(what)}</p>')
        if self.text.object != text:
            self.text.object = text
        self.text.visible = pinned

    def __panel__(self):
        return pn.Row(*self.buttons.values(), self.text, sizing_mode="stretch_width",
                      margin=0, stylesheets=[WRAP_CSS, FOCUS_CSS])
