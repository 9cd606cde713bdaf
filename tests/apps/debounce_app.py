"""Two sliders for tests/test_app_compat.py: one with Panel's server-side debounce, one through
``compat.skip_server_debounce``. The server records when a browser's change arrives (the
document's change callback) and when the slider's watcher runs, and sends the delay in the
``handled`` source: ``panel serve tests/apps/debounce_app.py``.
"""
import time

import panel as pn
from bokeh.models import ColumnDataSource
from bokeh.plotting import figure

from twomass_app.compat import skip_server_debounce

arrived: dict[str, float] = {}
handled = ColumnDataSource(name="handled", data={"slider": [], "delay_ms": []})


def on_document_change(event):          # a client's change is applied to the model: it arrived
    if getattr(event, "attr", None) == "value" and hasattr(event.model, "title"):
        arrived[event.model.title] = time.monotonic()


def on_value(event):                    # Panel handles the change: the watcher runs
    start = arrived.pop(event.obj.name, None)
    if start is not None:
        handled.data = {"slider": [event.obj.name], "delay_ms": [(time.monotonic() - start) * 1e3]}


default = pn.widgets.FloatSlider(name="Panel default", start=0, end=1, step=0.01, value=0.5)
at_once = skip_server_debounce(
    pn.widgets.FloatSlider(name="through compat", start=0, end=1, step=0.01, value=0.5))
for slider in (default, at_once):
    slider.param.watch(on_value, "value")
pn.state.curdoc.on_change(on_document_change)
fig = figure(height=100, width=100)
fig.scatter("delay_ms", "delay_ms", source=handled)
pn.Column(default, at_once, pn.pane.Bokeh(fig)).servable()
