"""The Identify tab and what a measurement does to the Compare tab, read off the rendered page.

Every number read is compared with the core's own computation for the same file
(``twomass.identify``, ``twomass.measured_margins`` on the loop of the URL's state), after each
thing a user does: pick an example, use its plant, upload a file that cannot be read, clear.
"""
from __future__ import annotations

import math

import pytest
from conftest import TIMEOUT_S, wait_until
from test_app_screen import (ALL_ELEMENTS_JS, _open, _read, _tab, _url, _wait_url, assert_screen_matches,
                             numbers_differ, url_state, wait_settled)

import twomass as tm
from twomass.examples import example_path
from twomass.identification import PARAMETERS

pytestmark = [pytest.mark.browser,
              pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")]

EXAMPLE = "frf_mill.csv"


def _table(page, name):
    return {r[0]: r[1:] for r in _read(page)["tables"].get(name, []) if r}


def _identify_mismatches(page, fit) -> list[str]:
    rows = _table(page, "identify")
    bad = []
    for name in PARAMETERS:
        k = 1e3 if name == "delay" else 1.0                # the delay is shown in ms
        if name not in rows:
            return [f"row {name} missing: {list(rows)}"]
        lo, hi = fit.ci[name]
        for text, want in ((rows[name][0], [fit.values[name] * k]),
                           (rows[name][1], [lo * k, hi * k])):
            why = numbers_differ(text, want)
            if why:
                bad.append(f"{name}: {why}")
    return bad


def _measured_rows_mismatches(page, fit, observers=("fast", "slow")) -> list[str]:
    """The gains tables' "measured plant" rows against measured_margins on the URL's state."""
    scen, _ = url_state(_url_search(page))
    bad = []
    for o in observers:
        rows = _table(page, f"gains-{o}")
        m = tm.measured_margins(scen.replace(observer=o).loop(o), fit.measured)
        gm = [m.gain_margin, 20 * math.log10(m.gain_margin)] if math.isfinite(m.gain_margin) \
            else [math.inf]
        for label, want in (("gain margin, measured plant", gm),
                            ("phase margin, measured plant", [m.phase_margin])):
            if label not in rows:
                bad.append(f"{o}: row {label!r} missing")
                continue
            why = numbers_differ(rows[label][0], want)
            if why:
                bad.append(f"{o}: {label}: {why}")
    return bad


def _url_search(page):
    return page.evaluate("() => location.search")


def test_an_example_is_fitted_used_and_overlaid(page):
    _open(page)
    before = _url(page)
    _tab(page, "Identify")
    page.locator("select:has(option:text-is('frf_mill.csv'))").select_option(label=EXAMPLE)
    fit = tm.identify(example_path(EXAMPLE))
    assert not wait_settled(lambda: _identify_mismatches(page, fit))
    status = " ".join(_read(page)["status"])
    assert EXAMPLE in status and f"NRMSE {fit.nrmse_db:.1f} dB" in status, status
    assert _url(page) == before                           # a measurement is not in the link
    # the Compare tab: the margins on the measurement, next to the model's
    _tab(page, "Compare")
    assert not wait_settled(lambda: _measured_rows_mismatches(page, fit))
    # its plant now: the link carries the identified parameters
    _tab(page, "Identify")
    page.get_by_role("button", name="Use this plant").click()
    assert _wait_url(page, "J_total", f"{fit.plant.J_total:.4g}"), _url(page)
    url = _url(page)
    assert float(url["K_s"]) == pytest.approx(fit.plant.K_s, rel=5e-4)
    assert float(url["inertia_ratio"]) == pytest.approx(fit.plant.inertia_ratio, rel=5e-4)
    assert float(url["shaft_damping"]) == pytest.approx(fit.plant.c_s, rel=5e-4)
    assert float(url["err_JM"]) == 0.0
    _tab(page, "Compare")
    assert_screen_matches(page, "Use this plant")         # every table is the new plant's
    assert not wait_settled(lambda: _measured_rows_mismatches(page, fit))
    assert page.errors == []


def test_a_bad_upload_names_its_line_and_changes_nothing(page):
    _open(page)
    _tab(page, "Identify")
    page.locator("select:has(option:text-is('frf_paper.csv'))").select_option(
        label="frf_paper.csv")
    fit = tm.identify(example_path("frf_paper.csv"))
    assert not wait_settled(lambda: _identify_mismatches(page, fit))
    before = _url(page)
    lines = example_path("frf_paper.csv").read_text().splitlines()
    lines[10] = lines[10].rsplit(",", 1)[0] + ",abc"       # line 11: a phase that is text
    page.locator("input[type=file][accept='.csv']").set_input_files(files=[{
        "name": "bad.csv", "mimeType": "text/csv", "buffer": "\n".join(lines).encode()}])
    assert wait_until(lambda: any("bad.csv" in a and "line 11, column phase_deg" in a
                                  for a in _read(page)["alerts"]), TIMEOUT_S), _read(page)["alerts"]
    assert _url(page) == before
    assert not _identify_mismatches(page, fit)            # the measurement before it stays
    # cleared: the table and the Compare tab's measured rows go
    page.get_by_role("button", name="Clear measurement").click()
    assert wait_until(lambda: not _table(page, "identify"), TIMEOUT_S)
    _tab(page, "Compare")
    assert wait_until(lambda: "gain margin, measured plant" not in _table(page, "gains-fast")
                      and "gain margin" in _table(page, "gains-fast"), TIMEOUT_S)
    assert page.errors == []


_WIDEST = r"""() => {""" + ALL_ELEMENTS_JS + r"""  const box = sel => all.filter(sel).map(el => el.getBoundingClientRect())
    .filter(r => r.width > 0).map(r => [r.left, r.right]);
  return {page: document.documentElement.scrollWidth, width: window.innerWidth,
          table: box(el => el.tagName === 'TABLE' && el.dataset.table === 'identify'),
          canvas: box(el => el.tagName === 'CANVAS'),
          buttons: box(el => el.tagName === 'BUTTON' && /Use this plant|Clear measurement/
                                                        .test(el.textContent))};
}"""


def test_on_a_phone_the_tab_fits_the_screen(new_page):
    """390 x 844: the upload, the example, the buttons, the table and the plots wrap inside the
    screen (the row of four controls once made the page 570 px wide)."""
    page = new_page({"width": 390, "height": 844})
    _open(page)
    _tab(page, "Identify")
    page.locator("select:has(option:text-is('frf_mill.csv'))").select_option(label=EXAMPLE)
    assert wait_until(lambda: _table(page, "identify"), TIMEOUT_S)
    shown = page.evaluate(_WIDEST)
    assert shown["page"] <= shown["width"], shown["page"]
    assert shown["table"] and shown["canvas"] and len(shown["buttons"]) == 2, shown
    for left, right in shown["table"] + shown["canvas"] + shown["buttons"]:
        assert left >= 0 and right <= shown["width"] + 0.5, (left, right)
    assert page.errors == []
