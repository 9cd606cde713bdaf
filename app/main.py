"""twomass dashboard (placeholder until the dashboard issue lands): served by `panel serve app/`."""
import panel as pn

import twomass as tm

pn.extension()

_d = tm.design_fast(tm.TwoMassPlant.normalized(1.0))
pn.Column(
    "# twomass",
    f"Fast-observer design for R0 = 1: K = {_d.K:.4g}, H = {_d.H:.4g}, "
    f"Kp = {_d.Kp:.4g}, KI = {_d.KI:.4g}. The interactive dashboard is on its way.",
).servable(title="twomass")
