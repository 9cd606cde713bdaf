"""Floor of a first tab opening for bench_app.py ``--tab-floor``: a bare Panel app whose second
tab gets ``?n=`` figures of two 500-point lines each when it is first opened (as the
dashboard builds a tab's figures on opening). ``?mode=grid``: the figures in one Bokeh
gridplot (one pane) instead of a pane each."""
import numpy as np
import panel as pn
from bokeh.layouts import gridplot
from bokeh.models import ColumnDataSource
from bokeh.plotting import figure

pn.extension()
args = pn.state.session_args
n = int(args.get("n", [b"6"])[0]) if args.get("n", [b"6"])[0].isdigit() else 6
n = max(1, min(n, 12))
grid = args.get("mode", [b""])[0] == b"grid"
x = np.logspace(-1, 3, 500)


def figures():
    src = ColumnDataSource(name="freq_fast", data={"x": x, "y": np.sin(x), "z": np.cos(x)})
    figs = []
    for i in range(n):
        f = figure(height=230, sizing_mode="stretch_width", x_axis_type="log",
                   tools="pan,wheel_zoom,box_zoom,reset,save", title=f"figure {i + 1}")
        f.line("x", "y", source=src)
        f.line("x", "z", source=src)
        figs.append(f)
    if grid:
        rows = [figs[k:k + 2] for k in range(0, n, 2)]
        return pn.pane.Bokeh(gridplot(rows, sizing_mode="stretch_width", merge_tools=True),
                             sizing_mode="stretch_width")
    return pn.Column(*[pn.pane.Bokeh(f, sizing_mode="stretch_width") for f in figs],
                     sizing_mode="stretch_width")


first = ColumnDataSource(name="time_fast", data={"x": x, "y": np.sin(x)})
f0 = figure(height=300, sizing_mode="stretch_width")
f0.line("x", "y", source=first)
holder = pn.Column(sizing_mode="stretch_width")
tabs = pn.Tabs(("Main", pn.pane.Bokeh(f0)), ("Frequency responses", holder))
tabs.param.watch(lambda e: e.new == 1 and not holder.objects and
                 setattr(holder, "objects", [figures()]), "active")
tabs.servable()
