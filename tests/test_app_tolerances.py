"""The Tolerances tab read off the rendered page: what it says it computed is what the core
computes for the URL's state, a failing sample loads into Compare, a phone's screen holds it.
"""
from __future__ import annotations

import re

import pytest
from conftest import TIMEOUT_S, wait_until
from test_app_screen import _open, _read, _tab, _url, url_state

import twomass as tm
from twomass_app.tolerance_view import RATIOS, SPREADS, spread_of, tolerance_curve

pytestmark = [pytest.mark.browser,
              pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")]


def _status(page):
    return " ".join(s for s in _read(page)["status"] if "P(spec met)" in s or "Cancel" in s
                    or "Computing" in s or "Waiting" in s)


def test_the_probabilities_shown_are_the_computed_ones_and_a_failure_loads(page):
    _open(page)
    before = _url(page)
    _tab(page, "Tolerances")
    page.locator("select:has(option:text-is('1000'))").select_option(label="100")
    page.get_by_role("button", name="Compute tolerances").click()
    assert wait_until(lambda: "Done" in _status(page), TIMEOUT_S * 2), _status(page)
    scen, _ = url_state("?" + "&".join(f"{k}={v}" for k, v in before.items()))
    defaults = {k: d for k, (_, _, d) in SPREADS.items()}
    res = tolerance_curve(scen, spread_of(defaults, scen.to_dict()
                                          | {"torque_limit": scen.torque_limit}),
                          {"overshoot": 0.5, "settling_time": 20.0, "stable": True}, 100)
    shown = dict(re.findall(r"(fast|slow) (\d+)%", _status(page)))
    for o in ("fast", "slow"):
        assert int(shown[o]) == round(100 * res[1.0].probability[o]), (o, shown)
    # the table: every R0, both observers, the probability and its 95 % Wilson interval
    rows = _read(page)["tables"]["tolerances"]
    assert [float(r[0]) for r in rows] == list(RATIOS), rows
    for r0, *cells in rows:
        m = res[float(r0)]
        for o, cell in zip(("fast", "slow"), cells):
            p, lo, hi = map(float, re.match(r"([\d.]+) % \[([\d.]+) … ([\d.]+)\]",
                                            cell).groups())
            want = (m.probability[o], *m.interval[o])
            assert all(abs(a / 100 - b) <= 0.0005 for a, b in zip((p, lo, hi), want)), \
                (r0, o, cell, want)
    # the first failing sample in the list, loaded into Compare: the URL takes its values
    select = page.locator("select:has(option:text-matches('#\\\\d+'))")
    label = select.locator("option").first.text_content()
    observer, index = re.match(r"(\w+) #(\d+)", label).groups()
    page.get_by_role("button", name="Load into Compare").click()
    want = res[1.0].scenario(scen, int(index), observer)
    assert wait_until(lambda: abs(float(_url(page).get("err_JL", "nan")) - want.err_JL)
                      < 1e-3 * max(1, abs(want.err_JL)), TIMEOUT_S), _url(page)
    assert page.errors == []


def test_cancel_stops_and_says_so(page):
    _open(page)
    _tab(page, "Tolerances")
    # 1,000 samples per R0 (12,000 runs, seconds): the click arrives while it runs
    page.locator("select:has(option:text-is('1000'))").select_option(label="1000")
    page.get_by_role("button", name="Compute tolerances").click()
    page.get_by_role("button", name="Cancel").click()
    assert wait_until(lambda: "Cancelled" in _status(page), TIMEOUT_S), _status(page)
    assert page.errors == []


def test_on_a_phone_the_tab_fits_the_screen(new_page):
    page = new_page({"width": 390, "height": 844})
    _open(page)
    _tab(page, "Tolerances")
    assert wait_until(lambda: page.evaluate("() => document.documentElement.scrollWidth")
                      <= 390, TIMEOUT_S), page.evaluate(
        "() => document.documentElement.scrollWidth")
    labels = [label for label, _, _ in SPREADS.values()] + ["overshoot at most",
                                                              "settling time at most (s)"]
    for label in labels:                      # each number entry drawn (none collapsed to 0 px)
        box = page.get_by_label(label, exact=True).bounding_box()
        assert box is not None and box["width"] >= 100 and box["height"] >= 20, (label, box)
        assert 0 <= box["x"] and box["x"] + box["width"] <= 390.5, (label, box)
    for name in ("Compute tolerances", "Cancel", "Load into Compare"):
        box = page.get_by_role("button", name=name).bounding_box()
        assert box is not None and box["x"] + box["width"] <= 390.5, (name, box)
    assert page.errors == []
