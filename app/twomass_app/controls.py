"""The dashboard's input controls: each shows one state field and asks for changes to it.

A control never writes the state. It sends what the widget holds (whatever a client sent over
the websocket: ``None``, NaN, a string, a huge number) to ``request(changes, source)``, which
checks it on the server exactly as a link is checked (:func:`state.check_value`, then the
cross-field :func:`state.repair`) and returns whether it was taken; a refused value puts the
widget back on the value in use. After every update the dashboard calls :meth:`show`, which
puts the value in use on the widget (a disabled control shows the value the design uses, e.g.
r = p = 1 + R0), widening a slider's range when the value lies outside it.
"""
from __future__ import annotations

import contextlib
import math
import numbers
from typing import Callable

import panel as pn
import param
from bokeh.models import CustomJSTickFormatter

from .compat import guard_client_changes, skip_server_debounce

#: request(changes, source) -> bool: True when every change was taken.
Request = Callable[[dict, str], bool]
#: refuse(source, message): a value that cannot even be asked for (an event on a disabled control).
Refuse = Callable[[str, str], None]
SLIDER_WIDTH = 290

#: The slider's value text: ``decimals`` digits after the point, or 3 significant digits in
#: scientific notation for values that would show as 0 or as a long number.
_VALUE_JS = """
const a = Math.abs(tick);
if (tick === 0) { return "0"; }
if (a < 0.5 * Math.pow(10, -decimals) || a >= 1e5) {
  return tick.toExponential(2).replace(/\\.?0+e/, "e");
}
return tick.toFixed(decimals);
"""


def value_format(decimals: int) -> CustomJSTickFormatter:
    """Formatter of a slider's value text (shown in its title)."""
    return CustomJSTickFormatter(code=_VALUE_JS, args={"decimals": int(decimals)})


def log_format() -> CustomJSTickFormatter:
    """Formatter of a log10 slider: the value 10^tick with 3 significant digits."""
    return CustomJSTickFormatter(code="return Number(Math.pow(10, tick).toPrecision(3)).toString()")


def _finite(v) -> bool:
    """A finite real number (not a bool)."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)


def clean(v):
    """A finite float without the noise of slider steps (0.22999999999999998 -> 0.23).

    Anything else (None, NaN, a string) is returned as it is, for the server's check to refuse.
    """
    return float(f"{float(v):.12g}") if _finite(v) else v


def refusal(prop: str, raw, why: str) -> str:
    """The notice text for a refused client change (:func:`compat.guard_client_changes`)."""
    if prop in ("value", "value_throttled", "active"):
        big = isinstance(raw, int) and abs(raw) >= 1e15       # str() fails above 4,300 digits
        text = f"a {int(raw.bit_length() * 0.30103) + 1}-digit number" if big else str(raw)[:40]
        return f"{text!r} {why}"
    return f"the page cannot change its {prop!r}"


def same(a, b) -> bool:
    """Equal, or floats within the noise that :func:`clean` removes (no echo to the browser)."""
    if isinstance(a, float) and isinstance(b, float) and math.isfinite(a) and math.isfinite(b):
        return abs(a - b) <= 1e-9 * max(1.0, abs(a), abs(b))
    return type(a) is type(b) and a == b


def show_on_slider(slider, value: float, soft: tuple[float, float]) -> None:
    """Put ``value`` on a slider, widening its soft range to hold it."""
    start, end = min(soft[0], value), max(soft[1], value)
    changes = {k: v for k, v in (("start", start), ("end", end), ("value", value))
               if not same(getattr(slider, k), v)}
    if changes:
        slider.param.update(**changes)


class Control(pn.viewable.Viewer):
    """One field (or two, for a switch + slider pair) shown and asked for by its widgets."""

    def __init__(self, state, request: Request, refuse: Refuse, label: str, **params):
        super().__init__(**params)
        self.state, self._request, self._refuse = state, request, refuse
        self.label = label
        self._in_use: dict = {}
        self._quiet = False

    def _bind(self, widget, handler):
        skip_server_debounce(widget)
        guard_client_changes(widget, lambda prop, raw: self._refused(
            refusal(prop, raw, "is not one of the choices" if hasattr(widget, "options")
                    else "is not a value this control takes")))
        widget.param.watch(lambda event: None if self._quiet else handler(event.new), "value")
        return widget

    def _ask(self, changes: dict) -> None:
        if not self._request(changes, self.label):
            self.show(self._in_use)

    def _refused(self, message: str) -> None:
        self._refuse(self.label, message)
        self.show(self._in_use)

    @contextlib.contextmanager
    def _showing(self, in_use):
        self._in_use = dict(in_use or {})
        self._quiet = True
        try:
            yield
        finally:
            self._quiet = False

    def show(self, in_use: dict | None = None) -> None:
        """Put the state's value (or, for a design default, the value in use) on the widgets."""
        raise NotImplementedError


class NumberSlider(Control):
    """A slider for a number field; its range widens to show a value set by a link or a file."""

    def __init__(self, state, request, refuse, name, *, soft, step, decimals, label=None):
        p = state.param[name]
        super().__init__(state, request, refuse, label or p.label)
        self.field, self.soft = name, soft
        self.widget = self._bind(pn.widgets.FloatSlider(
            label=self.label, start=soft[0], end=soft[1], step=step, format=value_format(decimals),
            value=min(max(getattr(state, name), soft[0]), soft[1]), width=SLIDER_WIDTH),
            lambda v: self._ask({self.field: clean(v)}))

    def show(self, in_use=None):
        with self._showing(in_use):
            show_on_slider(self.widget, getattr(self.state, self.field), self.soft)

    def __panel__(self):
        return self.widget


class LogSlider(Control):
    """The inertia ratio R0 on a log10 slider (3 significant digits, eq. (5))."""

    def __init__(self, state, request, refuse, name="inertia_ratio", *, step=0.01):
        super().__init__(state, request, refuse, "Inertia ratio R0 (log scale)")
        self.field = name
        lo, hi = state.param[name].bounds
        self.soft = (math.log10(lo), math.log10(hi))
        self.widget = self._bind(pn.widgets.FloatSlider(
            label=self.label, start=self.soft[0], end=self.soft[1], step=step,
            format=log_format(), value=math.log10(getattr(state, name)), width=SLIDER_WIDTH),
            self._changed)

    def _changed(self, v):
        if _finite(v):
            v = float(f"{10 ** min(max(float(v), -300.0), 300.0):.3g}")
        self._ask({self.field: v})

    def show(self, in_use=None):
        with self._showing(in_use):
            show_on_slider(self.widget, math.log10(getattr(self.state, self.field)), self.soft)

    def __panel__(self):
        return self.widget


class OptionalNumber(Control):
    """A number that may be left to the design: a checkbox ("from the design") and a slider.

    While the checkbox is on the slider is disabled and shows the value the design uses
    (``in_use[name]``), e.g. the slow observer's r = p = 1 + R0 (eq. 38).
    """

    def __init__(self, state, request, refuse, name, *, auto_label, label, soft, step,
                 decimals):
        super().__init__(state, request, refuse, label)
        self.field, self.soft = name, soft
        value = getattr(state, name)
        self.auto = self._bind(pn.widgets.Checkbox(label=auto_label, value=value is None),
                               self._auto_changed)
        self.slider = self._bind(pn.widgets.FloatSlider(
            label=label, start=soft[0], end=soft[1], step=step, format=value_format(decimals),
            value=soft[0] if value is None else min(max(value, soft[0]), soft[1]),
            disabled=value is None, width=SLIDER_WIDTH), self._slider_changed)

    def _auto_changed(self, on):
        if on is True:
            self._ask({self.field: None})
        elif on is False:
            self._ask({self.field: clean(self.slider.value)})
        else:
            self._refused(f"{on!r} is not on or off")

    def _slider_changed(self, v):
        if getattr(self.state, self.field) is None:
            self._refused(f"{v!r} refused: the slider is off while "
                          f"'{self.auto.label}' is checked")
        else:
            self._ask({self.field: clean(v)})

    def show(self, in_use=None):
        with self._showing(in_use):
            value = getattr(self.state, self.field)
            auto = value is None
            shown = self._in_use.get(self.field) if auto else value
            self.auto.value = auto
            self.slider.disabled = auto
            if shown is not None:
                show_on_slider(self.slider, shown, self.soft)

    def __panel__(self):
        return pn.Column(self.auto, self.slider, margin=0)


class LimitOrOff(Control):
    """The torque limit: a checkbox "no torque limit" and a slider (off means inf)."""

    def __init__(self, state, request, refuse, name="torque_limit", *, soft=(0.2, 5.0),
                 step=0.05, decimals=2):
        super().__init__(state, request, refuse, "Torque limit ±")
        self.field, self.soft = name, soft
        value = getattr(state, name)
        off = math.isinf(value)
        self.off = self._bind(pn.widgets.Checkbox(label="no torque limit", value=off),
                              self._off_changed)
        self._parked = 1.2 if off else min(max(value, soft[0]), soft[1])   # shown while off
        self.slider = self._bind(pn.widgets.FloatSlider(
            label=self.label, start=soft[0], end=soft[1], step=step, format=value_format(decimals),
            value=self._parked, disabled=off, width=SLIDER_WIDTH), self._slider_changed)

    def _off_changed(self, off):
        if off is True:
            self._ask({self.field: math.inf})
        elif off is False:
            self._ask({self.field: clean(self.slider.value)})
        else:
            self._refused(f"{off!r} is not on or off")

    def _slider_changed(self, v):
        if math.isinf(getattr(self.state, self.field)):
            self._refused(f"{v!r} refused: the slider is off while 'no torque limit' is checked")
        elif not _finite(v):            # inf on the slider is not "off": that is the checkbox
            self._refused(f"{str(v)[:40]!r} is not a finite number (the limit is switched off "
                          "with 'no torque limit')")
        else:
            self._ask({self.field: clean(v)})

    def show(self, in_use=None):
        with self._showing(in_use):
            value = getattr(self.state, self.field)
            off = math.isinf(value)
            self.off.value = off
            updates = {"disabled": off, "show_value": not off,
                       "label": f"{self.label} (off)" if off else self.label}
            self.slider.param.update(**{k: v for k, v in updates.items()
                                        if getattr(self.slider, k) != v})
            if not off:
                show_on_slider(self.slider, value, self.soft)
                self._parked = value
            elif not same(self.slider.value, self._parked):   # a value sent to the off slider
                self.slider.value = self._parked

    def __panel__(self):
        return pn.Column(self.off, self.slider, margin=0)


class NumberInput(Control):
    """A typed number (spinner) for a field without a natural slider range."""

    def __init__(self, state, request, refuse, name, *, step=None, width=120, label=None):
        p = state.param[name]
        super().__init__(state, request, refuse, label or p.label)
        self.field = name
        self.widget = self._bind(pn.widgets.FloatInput(
            label=self.label, value=getattr(state, name), start=p.bounds[0], end=p.bounds[1],
            step=step or 0.1, width=width), lambda v: self._ask({self.field: clean(v)}))

    def show(self, in_use=None):
        with self._showing(in_use):
            value = getattr(self.state, self.field)
            if not same(self.widget.value, value):
                self.widget.value = value

    def __panel__(self):
        return self.widget


class Choice(Control):
    """A field with a few values: radio buttons, or a checkbox for a boolean."""

    def __init__(self, state, request, refuse, name, *, options=None, label=None):
        p = state.param[name]
        super().__init__(state, request, refuse, label or p.label)
        self.field = name
        if isinstance(p, param.Boolean):
            widget = pn.widgets.Checkbox(label=self.label, value=getattr(state, name))
        else:
            widget = pn.widgets.RadioButtonGroup(options=options or list(p.objects),
                                                 value=getattr(state, name))
        self.widget = self._bind(widget, lambda v: self._ask({self.field: v}))

    def show(self, in_use=None):
        with self._showing(in_use):
            value = getattr(self.state, self.field)
            if self.widget.value != value:
                self.widget.value = value

    def __panel__(self):
        return self.widget


#: Sliders of plain number fields: field -> (soft range, step, decimals shown).
SLIDERS = {
    "err_JL": ((-0.5, 0.5), 0.01, 2), "err_JM": ((-0.5, 0.5), 0.01, 2),
    "err_Ks": ((-0.5, 0.5), 0.01, 2), "backlash": ((0.0, 0.1), 0.001, 3),
    "ref_step": ((-2.0, 2.0), 0.05, 2), "disturbance_step": ((-2.0, 2.0), 0.05, 2),
    "disturbance_time": ((0.0, 100.0), 0.5, 1), "t_end": ((5.0, 200.0), 1.0, 1),
    "fast_cutoff_ratio": ((2.0, 100.0), 1.0, 1), "sample_time": ((0.0, 0.2), 0.005, 3),
}


class Controls(pn.viewable.Viewer):
    """Every control of the left panel (and the view switch), built on one state.

    Parameters
    ----------
    state : DashboardState
    request : callable
        ``request(changes, source) -> bool`` (the dashboard's one way in).
    refuse : callable
        ``refuse(source, message)``: a notice for an event that cannot be asked for.
    """

    def __init__(self, state, request: Request, refuse: Refuse, **params):
        super().__init__(**params)
        args = (state, request, refuse)
        c = {"inertia_ratio": LogSlider(*args)}
        for name, (soft, step, decimals) in SLIDERS.items():
            c[name] = NumberSlider(*args, name, soft=soft, step=step, decimals=decimals)
        c["torque_limit"] = LimitOrOff(*args)
        c["slow_r"] = OptionalNumber(*args, "slow_r", auto_label="slow r = p = 1 + R0 (eq. 38)",
                                     label="slow observer r", soft=(0.1, 20.0), step=0.05,
                                     decimals=2)
        c["fast_H"] = OptionalNumber(*args, "fast_H",
                                     auto_label="H from the indices (Hori: 0.8√5 = 1.789)",
                                     label="fast design H", soft=(1.05, 4.0), step=0.01,
                                     decimals=3)
        for name in ("J_total", "K_s"):
            c[name] = NumberInput(*args, name)
        for name in ("gamma1", "gamma2", "gamma3"):
            c[name] = NumberInput(*args, name, step=0.05, width=90)
        c["anti_windup"] = Choice(*args, "anti_windup")
        c["reference_path"] = Choice(*args, "reference_path",
                                     options={"PI": "pi", "I-P (no PI zero)": "ip"})
        c["view"] = Choice(*args, "view")
        self.items = c

    def show(self, in_use: dict) -> None:
        """Show the state (and the design's values in use) on every control."""
        for control in self.items.values():
            control.show(in_use)

    def __panel__(self):
        c = self.items
        return pn.Column(
            "### Plant and model error", c["inertia_ratio"], c["err_JL"], c["err_JM"],
            c["err_Ks"], pn.Row(c["J_total"], c["K_s"]),
            "### Nonlinearities", c["backlash"], c["torque_limit"],
            "### Test signals", c["ref_step"], c["disturbance_step"], c["disturbance_time"],
            c["t_end"],
            "### Observers", c["fast_cutoff_ratio"], c["slow_r"], c["anti_windup"],
            c["sample_time"],
            "### Design variants", pn.Row(c["gamma1"], c["gamma2"], c["gamma3"]),
            c["fast_H"], c["reference_path"],
            width=320)
