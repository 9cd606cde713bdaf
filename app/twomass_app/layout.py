"""The page on a narrow screen (a phone): one column, the controls in a drawer.

Panel lays a page out once, on the server, without knowing the screen. The page is one layout
for every screen, and narrow screens get it re-flowed by CSS in the layouts' own shadow roots
(``stylesheets=``: media queries, public Panel API):

- :data:`FLOW_CSS` on a row turns it into a column below :data:`NARROW_PX` (the controls above
  the tabs; the two observer columns one above the other; the two robustness maps);
- :data:`WRAP_CSS` lets a row's items wrap there (the map's choices, the export buttons, the
  history buttons); :data:`HEADER_CSS` lets the header wrap on any screen too narrow for it;
- :data:`FILL_CSS` on a fixed-width column makes it the screen's width there;
- :data:`TOUCH_CSS` (:func:`touch`) gives every control a touch target of 40 px there, and
  :data:`PLOTS_FIRST_CSS` puts an observer's plots above its gains table;
- the controls sit in a collapsible card ("Parameters", :func:`drawer`); :data:`DRAWER_JS`
  folds it when the page opens on a narrow screen, so that the plots are on the first screen;
- :data:`PAGE_TEMPLATE` adds the viewport meta tag (without it a phone lays the page out ~1000
  px wide and shrinks it to ~39 %).
"""
from __future__ import annotations

import panel as pn

#: Screens up to this width (CSS px) get the one-column page.
NARROW_PX = 700
_NARROW = f"@media (max-width: {NARROW_PX}px)"

#: A row re-flowed into a column on a narrow screen (its children full width, in order, each
#: as tall as its content: in a row they grow along the row, which in a column would be their
#: height, from 0).
FLOW_CSS = f"""{_NARROW} {{
  :host {{ flex-direction: column !important; flex-wrap: nowrap !important;
          width: 100% !important; }}
  :host > * {{ flex: 0 0 auto !important; width: auto !important; max-width: 100% !important; }}
}}"""
#: The Compare view's row of columns: each at least ~420 px wide, so that a third column that
#: does not fit goes to a line of its own (below the others, as wide as they are together).
COLUMNS_CSS = """:host { flex-wrap: wrap !important; }
:host > * { flex: 1 1 420px !important; min-width: 0 !important; }"""
#: A row whose items wrap onto more lines on a narrow screen.
WRAP_CSS = f"""{_NARROW} {{
  :host {{ flex-wrap: wrap !important; }}
}}"""
#: The page's header: its items wrap onto a second line on any screen too narrow for them.
HEADER_CSS = ":host { flex-wrap: wrap !important; row-gap: 4px; }"
#: A bar that stays at the top of the window while the page scrolls under it (the machine's
#: player: its cursor is on the plots below).
STICKY_CSS = (f"@media (min-width: {NARROW_PX + 1}px) {{ :host {{ position: sticky; top: 0; "
              "z-index: 10; background: #fff; } }")
#: A fixed-width column as wide as the screen on a narrow screen.
FILL_CSS = f"""{_NARROW} {{
  :host {{ width: 100% !important; max-width: 100% !important; }}
}}"""

#: Tables and paragraphs (a long inline formula) wider than a narrow screen scroll inside
#: their own box; the page does not.
SCROLL_WIDE_CSS = f"""{_NARROW} {{
  table {{ display: block; overflow-x: auto; max-width: 100%; }}
  p, li {{ overflow-x: auto; max-width: 100%; }}
}}"""
#: Touch targets of at least 40 px on a narrow screen (a control's own shadow root: buttons,
#: inputs, tab headers, a checkbox with its label, a slider handle's touch area); tab headers
#: wrap onto more lines; a number box loses its 20 px spin arrows (it is typed on a phone).
TOUCH_CSS = f"""{_NARROW} {{
  .bk-btn, button, select, input:not([type=checkbox]), .bk-input {{ min-height: 40px; }}
  :host(.bk-Checkbox) {{ min-height: 40px; display: flex; align-items: center; }}
  input[type=checkbox] {{ width: 20px; height: 20px; }}
  .bk-spin-btn {{ display: none !important; }}
  .bk-header, .bk-headers-wrapper, .bk-headers {{ flex-wrap: wrap; }}
  .bk-tab {{ min-height: 40px; display: flex; align-items: center; }}
  .noUi-touch-area {{ position: absolute; left: -14px; right: -14px; top: -14px;
                      bottom: -14px; width: auto; height: auto; }}
}}"""
#: A column whose first child (an observer's gains table; the first ``div`` of its shadow root,
#: after the ``style`` elements) goes below the rest (its plots) on a narrow screen: the plots
#: are what a phone shows first.
PLOTS_FIRST_CSS = f"""{_NARROW} {{
  :host > div:first-of-type {{ order: 1; }}
}}"""


#: A column whose first two children (the paper guide and the pin above the Compare tab) go
#: last on a narrow screen, after the plots.
FIRST_LAST_CSS = f"""{_NARROW} {{
  :host > div:nth-of-type(-n+2) {{ order: 1; }}
}}"""


#: Presentation mode (``state.presentation``): the page's own text sizes, as CSS custom
#: properties on the page's root (inherited into every shadow root). Without it each rule
#: falls back to its normal size.
PRESENT_CSS = """:host { --tm-table-font: 17px; --tm-note-font: 16px; --tm-text-font: 17px;
                      --tm-title-font: 19px; }"""
#: Presentation mode: the first three children of the Compare tab's column (the paper guide,
#: the pin and the verdict's line) go below the plots.
PRESENT_ORDER_CSS = """:host > div:nth-of-type(-n+3) { order: 1; }"""


#: Tab headers wrap onto more lines when the tabs are narrower than their headers (a zoomed
#: page, a narrow column), instead of being cut off.
TABS_WRAP_CSS = ".bk-header, .bk-headers-wrapper, .bk-headers { flex-wrap: wrap; }"


#: A focus ring a keyboard user sees (3 px, 7:1 on white), on every control and tab header.
FOCUS_CSS = """:focus-visible, .noUi-handle:focus, .bk-tab:focus-visible {
  outline: 3px solid #00457a !important; outline-offset: 2px; }"""


def touch(widget):
    """``widget`` with :data:`TOUCH_CSS` and :data:`FOCUS_CSS` among its stylesheets
    (returned)."""
    widget.stylesheets = [*widget.stylesheets, TOUCH_CSS, FOCUS_CSS]
    return widget


#: The page's head gets the viewport meta tag (Bokeh's ``Document.template``; Panel renders a
#: string template as an extension of its base page).
PAGE_TEMPLATE = ("{% block inner_head %}{{ super() }}"
                 '<meta name="viewport" content="width=device-width, initial-scale=1">'
                 "{% endblock %}")

#: The name of the drawer's model in the page.
DRAWER = "controls_drawer"
#: On ``document_ready``: a narrow screen starts with the controls' drawer folded (the server
#: learns it as any change of the card; a wide screen keeps it open).
DRAWER_JS = f"""
const card = Bokeh.documents[0].get_model_by_name('{DRAWER}');
if (card && window.matchMedia('(max-width: {NARROW_PX}px)').matches) {{ card.collapsed = true; }}
"""


def drawer(*objects, width: int) -> pn.Card:
    """The controls' drawer: a card titled "Parameters", ``width`` px wide and open (the
    screen's width, and folded, on a narrow screen)."""
    return pn.Card(*objects, title="Parameters", collapsible=True, collapsed=False,
                   name=DRAWER, width=width, stylesheets=[FILL_CSS, TOUCH_CSS, FOCUS_CSS])
