"""The twomass dashboard (Panel + Bokeh). Served by ``panel serve app/``."""
