"""The Theory tab alone, for tests/test_app_theory.py: ``panel serve tests/apps/theory_app.py``.

Loads MathJax the way the dashboard must (``pn.extension('mathjax')``).
"""
import sys
from pathlib import Path

import panel as pn

APP_DIR = str(Path(__file__).resolve().parents[2] / "app")
if APP_DIR not in sys.path:
    sys.path.insert(0, APP_DIR)

from twomass_app.theory import theory_panel  # noqa: E402

pn.extension("mathjax", notifications=False)
theory_panel().servable(title="twomass: theory")
