"""twomass dashboard entry point: ``panel serve app/`` serves it at /app."""
import logging

import panel as pn
from bokeh.models import CustomJS
from tornado.ioloop import IOLoop

from twomass_app.compat import (KEYBOARD_JS, PAINT_SHIMS_JS, quiet_close_after_a_lost_ping,
                               quiet_refused_client_values, serialize_without_defaults)
from twomass_app.dashboard import Dashboard
from twomass_app.layout import DRAWER_JS, PAGE_TEMPLATE
from twomass_app.views import HISTORY_KEYS_JS
from twomass_app.startup import (freeze_startup_heap, log_threading_layer,
                                 quiet_closed_websockets)

pn.extension(notifications=False)
logging.getLogger("twomass.app").setLevel(logging.INFO)
log_threading_layer()             # once per process: "numba threading layer: omp"
freeze_startup_heap(IOLoop.current())   # once per process: the start leaves the collector
quiet_closed_websockets(IOLoop.current().asyncio_loop)   # a page closed mid-update: one line
quiet_refused_client_values()     # a client value Bokeh refuses: one log line, no traceback
serialize_without_defaults()      # a page's pull: Bokeh's defaults are not computed to be dropped
quiet_close_after_a_lost_ping()   # a page closed just as Bokeh pinged it: one line, no traceback

dashboard = Dashboard(query=pn.state.session_args)     # the link applies before computing
pn.state.onload(dashboard.page_loaded)
pn.state.curdoc.js_on_event("document_ready", CustomJS(code=PAINT_SHIMS_JS))
pn.state.curdoc.js_on_event("document_ready", CustomJS(code=DRAWER_JS))   # a phone: folded
pn.state.curdoc.js_on_event("document_ready", CustomJS(code=HISTORY_KEYS_JS))   # Ctrl+Z
pn.state.curdoc.js_on_event("document_ready", CustomJS(code=KEYBOARD_JS))   # tabs, sliders
pn.state.curdoc.template = PAGE_TEMPLATE             # the viewport meta tag
# location=False: no panel Location, which parses the query itself and fails the whole session
# on a value Python cannot convert (an integer of > 4,300 digits); the app reads the link itself
dashboard.servable(title="twomass: fast vs slow disturbance observer", location=False)
