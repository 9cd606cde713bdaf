"""Baseline for bench_app.py: one slider, one line (the floor of any Panel update latency).

Panel's defaults; ``?debounce=0`` makes the server handle the change at once, as the
dashboard does (``twomass_app.compat.skip_server_debounce``, the one place of Panel's private
``_debounce``).
"""
import numpy as np
import panel as pn
from bokeh.models import ColumnDataSource
from bokeh.plotting import figure

from twomass_app.compat import skip_server_debounce

pn.extension()
x = np.linspace(0, 50, 2001)
src = ColumnDataSource(name="trivial", data={"x": x, "y": np.sin(x)})
fig = figure(height=300, sizing_mode="stretch_width")
fig.line("x", "y", source=src)
slider = pn.widgets.FloatSlider(label="a", start=0, end=1, step=0.01, value=0.2)
debounce = pn.state.session_args.get("debounce", [b""])[0]
if debounce.isdigit() and int(debounce) <= 1000:   # ?debounce=0: the dashboard's setting
    skip_server_debounce(slider, int(debounce))
slider.param.watch(lambda e: src.data.update(y=np.sin(x * (1 + e.new))), "value")
pn.Column(slider, pn.pane.Bokeh(fig)).servable()
