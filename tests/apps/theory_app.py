"""The Theory tab alone, for tests/test_app_theory.py: ``panel serve tests/apps/theory_app.py``.

No extension: the equations are MathML (twomass_app.mathml), drawn by the browser.
"""
import panel as pn

from twomass_app.theory import theory_panel

pn.extension(notifications=False)
theory_panel().servable(title="twomass: theory")
