"""The page on a phone (390×844) and on a projector (1366×768), read from the rendered page.

Issue 14, item 8: the viewport meta tag; one column with the controls in a drawer (folded on a
phone); plots the screen's width, on the first screen; no horizontal scroll on any tab; touch
targets of at least 40 px. A wide screen keeps the side-by-side page. Bounding boxes and
computed styles come from the DOM, shadow roots included (``twomass_app.layout``).
"""
from __future__ import annotations

import pytest
from conftest import wait_until
from test_app_screen import TIMEOUT_S, _open, _press, _tab, screen_mismatches, wait_settled

pytestmark = [pytest.mark.browser,
              pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")]

PHONE = {"width": 390, "height": 844}
PROJECTOR = {"width": 1366, "height": 768}
TOUCH_PX = 40

#: Boxes of what a user sees and touches, shadow roots included (visible ones only). A mobile
#: browser widens its layout viewport (innerWidth) to a page that overflows: both widths are
#: compared with the screen's.
_BOXES = r"""() => {
  const all = [];
  (function walk(root) { for (const el of root.querySelectorAll('*')) {
    all.push(el); if (el.shadowRoot) walk(el.shadowRoot); } })(document);
  const box = el => { const r = el.getBoundingClientRect();
    return {x: r.left, y: r.top + window.scrollY, w: r.width, h: r.height}; };
  const shown = el => { const r = el.getBoundingClientRect();
    return r.width > 0 && r.height > 0 && getComputedStyle(el).visibility !== 'hidden'; };
  const deep = n => n.nodeType === 3 ? n.textContent : n.nodeType !== 1 || n.tagName === 'STYLE'
      ? '' : [...(n.shadowRoot ? n.shadowRoot.childNodes : []), ...n.childNodes].map(deep).join(' ');
  const text = el => deep(el).replace(/\s+/g, ' ').trim();     // shadow roots' text included
  const pick = (test) => all.filter(el => test(el) && shown(el));
  const cls = (el, c) => el.classList && el.classList.contains(c);
  return {
    meta: (document.querySelector('meta[name=viewport]') || {}).content || null,
    scrollWidth: document.documentElement.scrollWidth, innerWidth: window.innerWidth,
    figures: pick(el => cls(el, 'bk-Figure')).map(el => box(el)),
    tabs: pick(el => cls(el, 'bk-tab')).map(el => ({...box(el), text: text(el)})),
    buttons: pick(el => el.tagName === 'BUTTON').map(el => ({...box(el), text: text(el)})),
    selects: pick(el => el.tagName === 'SELECT').map(el => box(el)),
    handles: pick(el => cls(el, 'noUi-touch-area')).map(el => box(el)),
    // every typed number box (a Spinner's input), drawn or not
    typed: all.filter(el => el.tagName === 'INPUT' && el.parentElement
                            && cls(el.parentElement, 'bk-spin-wrapper')).map(el => box(el)),
    checks: pick(el => cls(el, 'bk-Checkbox')).map(el => ({...box(el), text: text(el)})),
    drawer: pick(el => cls(el, 'card-title')).map(el => ({...box(el), text: text(el)})),
    gains: pick(el => el.tagName === 'TABLE' && el.dataset.table
                      && el.dataset.table.startsWith('gains-')).map(el => ({...box(el),
        name: el.dataset.table})),
  };
}"""


def _boxes(page):
    return page.evaluate(_BOXES)


def _small(items, label):
    """Items under the touch size, named."""
    return [f"{label} {it.get('text', '')!r}: {it['w']:.0f}x{it['h']:.0f} px" for it in items
            if it["h"] < TOUCH_PX - 0.5]


def _phone(new_page):
    page = new_page(PHONE, is_mobile=True, has_touch=True)
    _open(page)
    # the drawer folds on document_ready: wait until no slider is on screen
    assert wait_until(lambda: not _boxes(page)["handles"], TIMEOUT_S), "the drawer stays open"
    return page


def test_phone_shows_one_column_with_full_width_plots_on_the_first_screen(new_page):
    page = _phone(new_page)
    b = _boxes(page)
    assert b["meta"] == "width=device-width, initial-scale=1"
    assert b["scrollWidth"] <= b["innerWidth"] == PHONE["width"]
    cards = [d["text"] for d in b["drawer"]]    # the drawer, and the tables' folding cards
    assert cards[0] == "Parameters" and set(cards[1:]) <= {
        "Gains, margins and metrics", "Which observer does better, metric by metric"}, cards
    figs = b["figures"]
    assert len(figs) == 4, figs                 # both observers' speeds and torques
    for f in figs:                              # full width (the toolbar is inside the box)
        assert f["x"] >= -0.5 and f["x"] + f["w"] <= PHONE["width"] + 0.5, f
        assert f["w"] >= 0.9 * PHONE["width"], f
    # one above the other, none on another
    ys = sorted(figs, key=lambda f: f["y"])
    for upper, lower in zip(ys, ys[1:]):
        assert lower["y"] >= upper["y"] + upper["h"] - 0.5, (upper, lower)
    # the first plot starts on the first screen, above its gains table (plots first on a phone)
    assert ys[0]["y"] < PHONE["height"] - 150, ys[0]
    # the fast observer's two plots, its table, the slow observer's plots, its table
    gains = {g["name"]: g for g in b["gains"]}
    assert ys[1]["y"] < gains["gains-fast"]["y"] < ys[2]["y"] < gains["gains-slow"]["y"], (
        gains, ys)
    assert page.errors == []


def test_phone_tabs_scroll_free_and_touch_sized(new_page):
    page = _phone(new_page)
    bad = []
    for sub in ("Frequency responses", "Poles", "Coefficient diagram", "Time responses"):
        _tab(page, sub)
        page.wait_for_function("""(n) => { const fs = [];
            (function walk(r) { for (const el of r.querySelectorAll('*')) {
              if (el.classList.contains('bk-Figure') && el.getBoundingClientRect().width > 0)
                fs.push(el); if (el.shadowRoot) walk(el.shadowRoot); } })(document);
            return fs.length >= n; }""", arg=2)
        b = _boxes(page)
        if max(b["scrollWidth"], b["innerWidth"]) > PHONE["width"]:
            bad.append(f"{sub}: page {b['scrollWidth']} px wide on a {b['innerWidth']} px screen")
        bad += [f"{sub}: a figure {f['w']:.0f} px wide" for f in b["figures"]
                if f["w"] < 0.9 * PHONE["width"]]
    for main, shown in (("Robustness map", "Compute maps"), ("Variants", "Each row changes"),
                        ("Theory", "Comparison of Torsional Vibration Controls"),
                        ("Export / import", "Load parameters"), ("Compare", None)):
        _tab(page, main)
        if shown:
            page.get_by_text(shown).first.wait_for(state="visible")
        if main == "Robustness map":     # the maps too, once computed (small ones)
            page.locator("select").filter(has_text="30").first.select_option("10")
            page.get_by_role("button", name="Compute maps").tap()
            page.wait_for_function("""() => { const s = Bokeh.documents[0].get_model_by_name(
                'robustness_slow'); return !!(s && s.data.image && s.data.image.length === 1); }""")
        b = _boxes(page)
        if max(b["scrollWidth"], b["innerWidth"]) > PHONE["width"]:
            bad.append(f"{main}: page {b['scrollWidth']} px wide on a {b['innerWidth']} px screen")
        bad += [f"{main}: {x}" for x in _small(b["tabs"], "tab") + _small(b["buttons"], "button")]
        bad += [f"{main}: select {s['w']:.0f}x{s['h']:.0f} px" for s in b["selects"]
                if s["h"] < TOUCH_PX - 0.5]
    assert not bad, "\n".join(bad)
    assert page.errors == []


def test_phone_drawer_opens_with_touch_sized_controls_that_work(new_page):
    page = _phone(new_page)
    page.get_by_text("Parameters").first.tap()
    assert wait_until(lambda: len(_boxes(page)["handles"]) >= 10, TIMEOUT_S), "drawer not open"
    b = _boxes(page)
    assert max(b["scrollWidth"], b["innerWidth"]) <= PHONE["width"]
    small = [f"slider handle {h['w']:.0f}x{h['h']:.0f} px" for h in b["handles"]
             if min(h["w"], h["h"]) < TOUCH_PX - 0.5]
    small += _small(b["checks"], "checkbox") + _small(b["buttons"], "button")
    assert not small, "\n".join(small)
    # a change made in the drawer shows the values computed for it
    _press(page, "Inertia ratio R0", times=3)
    page.wait_for_function("() => new URLSearchParams(location.search).get('inertia_ratio')"
                           " !== '1'")
    assert not wait_settled(lambda: screen_mismatches(page))
    assert page.errors == []


def test_phone_drawer_shows_its_typed_number_boxes_and_they_work(new_page):
    """On a phone the number boxes lose their spin arrows, not themselves: the CSS hid the
    arrows' wrapper, which holds the input too (every box 0 x 0 px: J_total and K_s, which have
    no slider, could not be set at all)."""
    page = _phone(new_page)
    page.get_by_text("Parameters").first.tap()
    assert wait_until(lambda: len(_boxes(page)["handles"]) >= 10, TIMEOUT_S), "drawer not open"
    typed = _boxes(page)["typed"]
    assert len(typed) >= 20
    small = [t for t in typed if t["w"] < 60 or t["h"] < TOUCH_PX - 0.5]
    assert not small, small
    box = page.get_by_label("J_M + J_L (kg m²)", exact=False).first
    box.fill("2")
    box.press("Enter")
    assert wait_until(lambda: page.evaluate(
        "() => new URLSearchParams(location.search).get('J_total')") == "2", TIMEOUT_S)
    assert not wait_settled(lambda: screen_mismatches(page))
    assert page.errors == []


def test_projector_keeps_the_controls_beside_the_plots(new_page):
    page = new_page(PROJECTOR)
    _open(page)
    assert wait_until(lambda: len(_boxes(page)["handles"]) >= 10, TIMEOUT_S), "drawer folded"
    b = _boxes(page)
    assert b["scrollWidth"] <= b["innerWidth"]
    controls_right = max(h["x"] + h["w"] for h in b["handles"])
    figs = b["figures"]
    assert len(figs) == 4
    assert all(f["x"] >= controls_right - 20 for f in figs), (controls_right, figs)
    # the two observers side by side: two columns of two plots, the same rows
    left, right = sorted(figs, key=lambda f: f["x"])[:2], sorted(figs, key=lambda f: f["x"])[2:]
    assert max(f["x"] + f["w"] for f in left) <= min(f["x"] for f in right) + 0.5, figs
    assert abs(min(f["y"] for f in left) - min(f["y"] for f in right)) < 60, figs
    assert page.errors == []
