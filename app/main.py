"""twomass dashboard entry point: ``panel serve app/`` serves it at /app."""
import logging

import panel as pn
from bokeh.models import CustomJS

from twomass_app.compat import PAINT_SHIMS_JS, quiet_refused_client_values
from twomass_app.dashboard import Dashboard, release_memory

pn.extension("mathjax", notifications=False)   # the Theory tab's equations, served locally
logging.getLogger("twomass.app").setLevel(logging.INFO)
quiet_refused_client_values()     # a client value Bokeh refuses: one log line, no traceback

dashboard = Dashboard(query=pn.state.session_args)     # the link applies before computing
pn.state.onload(dashboard.page_loaded)
pn.state.curdoc.js_on_event("document_ready", CustomJS(code=PAINT_SHIMS_JS))
pn.state.on_session_destroyed(release_memory)
dashboard.servable(title="twomass: fast vs slow disturbance observer")
