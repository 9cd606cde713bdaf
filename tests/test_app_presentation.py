"""Presentation mode (issue 14, item 7): a toggle and ``?presentation=on``.

Read from the page: the computed font sizes of the tables, legends and words (CSS, shadow
roots included) and of the figures (BokehJS's own models, which draw the canvas), the boxes of
both observers' speed and torque figures at 1366 x 768, no horizontal scroll and a plot on the
first screen at 150 % zoom (911 x 512 CSS px at 1.5 device pixels per px), the tables folded
and unfolded by a click, and the whole screen against the core after each change
(``test_app_screen.screen_mismatches``).
"""
from __future__ import annotations

import pytest
from conftest import wait_until

from test_app_screen import TIMEOUT_S, _open, _url, screen_mismatches, wait_settled

#: Sizes in CSS px of the page's text and the figures' fonts, and the figures' boxes.
_SIZES = r"""() => {
  const all = [];
  (function walk(root) {
    for (const el of root.querySelectorAll('*')) {
      all.push(el);
      if (el.shadowRoot) walk(el.shadowRoot);
    }
  })(document);
  const px = el => parseFloat(getComputedStyle(el).fontSize);
  const shown = el => { const r = el.getBoundingClientRect(); return r.height > 0 && r.width > 0; };
  const pick = sel => all.filter(el => el.matches && el.matches(sel) && shown(el)).map(px);
  const doc = Bokeh.documents[0];
  const figs = [], boxes = {};
  for (const m of doc._all_models.values()) {
    if (m.type !== 'Figure') continue;
    const view = Bokeh.index.find_one(m);            // the figure's view in the page, if shown
    const r = view ? view.el.getBoundingClientRect() : null;
    if (!r || r.height === 0) continue;
    const title = m.title ? m.title.text : '';
    const axes = [...m.below, ...m.left];
    figs.push({title, title_px: m.title ? parseFloat(m.title.text_font_size) : null,
               tick_px: Math.min(...axes.map(a => parseFloat(a.major_label_text_font_size))),
               label_px: Math.min(...axes.map(a => parseFloat(a.axis_label_text_font_size)))});
    boxes[title] = {top: r.top, bottom: r.bottom, left: r.left, right: r.right};
  }
  return {table: pick('table.tm-table td'), legend: pick('.tm-legend span'),
          words: pick('.tm-annot'), figs, boxes,
          scroll: [document.documentElement.scrollWidth, window.innerWidth],
          cards: ['gains_card_fast', 'gains_card_slow', 'verdict_card'].map(n => {
            const m = doc.get_model_by_name(n), v = m ? Bokeh.index.find_one(m) : null;
            return [n, v ? v.el.getBoundingClientRect().height : null]; })};
}"""

TIME_TITLES = [f"{o} observer: {k}" for o in ("fast", "slow") for k in ("speeds", "torques")]


def _sizes(page):
    return page.evaluate(_SIZES)


def _large(page) -> list[str]:
    """Why the page is not in presentation mode's sizes (>= 16 px), or []."""
    s, bad = _sizes(page), []
    for what in ("table", "legend", "words"):
        if s[what] and min(s[what]) < 16:
            bad.append(f"{what} text {min(s[what])} px")
    for f in s["figs"]:
        if f["tick_px"] < 16 or f["label_px"] < 16 or (f["title_px"] or 99) < 16:
            bad.append(f"figure {f['title']!r}: {f}")
    return bad


def test_presentation_by_link_at_1366_puts_four_plots_on_the_first_screen(page):
    _open(page, "?presentation=on")
    assert not wait_settled(lambda: _large(page) or screen_mismatches(page, controls=False))
    s = _sizes(page)
    for title in TIME_TITLES:
        box = s["boxes"].get(title)
        assert box is not None, (title, list(s["boxes"]))
        assert 0 <= box["top"] and box["bottom"] <= 768, (title, box)
    left = {t: s["boxes"][t]["left"] for t in TIME_TITLES}
    assert left["fast observer: speeds"] < left["slow observer: speeds"]      # side by side
    assert s["scroll"][0] <= s["scroll"][1]
    # the tables are folded and unfold with a click; what they show is the computed
    folded = dict(s["cards"])
    assert all(h is not None and h < 60 for h in folded.values()), folded
    page.locator("button.card-header", has_text="Gains, margins and metrics").first.click()
    assert wait_until(lambda: dict(_sizes(page)["cards"])["gains_card_fast"] > 300, TIMEOUT_S)
    assert not wait_settled(lambda: _large(page) or screen_mismatches(page, controls=False))
    assert page.errors == []


def test_the_toggle_switches_sizes_back_and_forth_and_the_link_follows(page):
    _open(page)
    s = _sizes(page)
    assert s["table"] and max(s["table"]) < 16                  # normal: 13 px tables
    assert all(f["tick_px"] == 11 for f in s["figs"])
    page.get_by_role("button", name="presentation", exact=True).click()
    assert wait_until(lambda: _url(page).get("presentation") == "on", TIMEOUT_S)
    assert not wait_settled(lambda: _large(page))
    page.get_by_role("button", name="normal", exact=True).click()
    assert wait_until(lambda: _url(page).get("presentation") == "off", TIMEOUT_S)
    assert wait_until(lambda: all(f["tick_px"] == 11 for f in _sizes(page)["figs"]), TIMEOUT_S)
    assert max(_sizes(page)["table"]) < 16
    assert not wait_settled(lambda: screen_mismatches(page))
    assert page.errors == []


@pytest.fixture
def zoomed(new_page):
    """A page at 150 % zoom on a 1366 x 768 screen: 911 x 512 CSS px, 1.5 device px per px."""
    return new_page({"width": 911, "height": 512}, device_scale_factor=1.5)


def test_presentation_at_150_percent_zoom_has_no_sideways_scroll_and_shows_a_plot(zoomed):
    _open(zoomed, "?presentation=on")
    assert not wait_settled(lambda: _large(zoomed))
    s = _sizes(zoomed)
    assert s["scroll"][0] <= s["scroll"][1], s["scroll"]
    box = s["boxes"]["fast observer: speeds"]
    assert box["top"] < 512 - 100 and box["right"] <= 911, box      # on the first screen
    for sub in ("Stability", "Coefficient diagram"):                # every sub-tab reachable
        tab = zoomed.locator(".bk-tab", has_text=sub).first
        r = tab.bounding_box()
        assert r is not None and r["x"] + r["width"] <= 911, (sub, r)
    assert zoomed.errors == []
