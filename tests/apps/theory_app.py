"""The Theory tab alone, for tests/test_app_theory.py: ``panel serve tests/apps/theory_app.py``.

Loads MathJax the way the dashboard must (``pn.extension('mathjax')``).
"""
import panel as pn

from twomass_app.theory import theory_panel

pn.extension("mathjax", notifications=False)
theory_panel().servable(title="twomass: theory")
