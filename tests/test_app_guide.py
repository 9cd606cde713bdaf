"""The paper's figures as guided presets (issue 14, item 10): choose, step, read the caption.

In-process: :class:`twomass_app.guide.GuideView` on a store without a session. In the browser:
the select, Next / Previous, a key press away from the figure and "Back to the figure", and a
link; after each the caption's numbers are compared with a fresh simulation of the URL's state
(its design's K, H or r, γ_4, the metrics, the lowest motor torque in the 5 s after the load
step) and the whole screen with the core (``test_app_screen.screen_mismatches``).
"""
from __future__ import annotations

import re
from urllib.parse import parse_qsl

import numpy as np
from conftest import wait_until

import twomass as tm
from test_app_screen import (TIMEOUT_S, _open, _press, _read, numbers_differ, screen_mismatches,
                             url_state, wait_settled)
from twomass_app.guide import GuideView, differences, figure_values
from twomass_app.paper_figures import FIGURES
from twomass_app.store import Store

ORDER = [f.key for f in FIGURES]


def test_the_eight_figures_are_the_papers_section_5():
    # Figs. 14(a)-(d) fast, 15(a)-(d) slow, each at R0 = 0.2, 1, 2, 5 (section 5, Fig. 13's
    # errors, backlash and limit: the dashboard's defaults)
    assert ORDER == ["14a", "14b", "14c", "14d", "15a", "15b", "15c", "15d"]
    for f in FIGURES:
        assert f.observer == ("fast" if f.key.startswith("14") else "slow")
        assert f.inertia_ratio == {"a": 0.2, "b": 1.0, "c": 2.0, "d": 5.0}[f.key[-1]]
        v = figure_values(f.key)
        assert tm.Scenario(**{k: x for k, x in v.items() if k != "view"}) == tm.Scenario(
            inertia_ratio=f.inertia_ratio)
        assert v["view"] == f.observer


def test_choosing_stepping_and_changing_in_process():
    s = Store()
    g = GuideView(s)
    assert not g.caption.visible and g.select.value == "none"
    g.select.value = "14a"
    assert (s.state.figure, s.state.inertia_ratio, s.state.view) == ("14a", 0.2, "fast")
    assert g.caption.visible and 'data-guide="14a"' in g.caption.object
    assert g.buttons["‹ Previous"].disabled and not g.buttons["Next ›"].disabled
    assert not g.buttons["Back to the figure"].visible
    g.buttons["Next ›"].clicks += 1
    assert (s.state.figure, s.state.inertia_ratio) == ("14b", 1.0)
    s.state.err_JL = 0.35
    assert differences("14b", s.state) == ["Load inertia error +35 % (figure: +20 %)"]
    assert g.buttons["Back to the figure"].visible and "changed since the figure" in g.caption.object
    g.buttons["Back to the figure"].clicks += 1
    assert s.state.err_JL == 0.2 and not g.buttons["Back to the figure"].visible
    s.undo()                                           # the figure's state was one step
    assert s.state.err_JL == 0.35
    for _ in range(10):
        g._step(+1, "Next ›")
    assert s.state.figure == "15d" and g.buttons["Next ›"].disabled
    assert s.notices == ["Next ›: there is no figure after the last: nothing was changed"]
    g.select.value = "none"
    assert s.state.figure == "none" and not g.caption.visible
    assert s.state.inertia_ratio == 5.0                # leaving the figure keeps its state
    assert g.buttons["‹ Previous"].disabled and not g.buttons["Next ›"].disabled
    g._step(-1, "‹ Previous")                          # a crafted click on the disabled button
    assert s.notices == ["‹ Previous: there is no figure before this one: nothing was changed"]
    g._back()                                          # and on the hidden one
    assert s.notices == ["Back to the figure: no figure is followed: nothing was changed"]
    assert s.state.figure == "none"


def _caption(page):
    return page.evaluate(r"""() => {
      const found = [];
      (function walk(root) {
        for (const el of root.querySelectorAll('*')) {
          if (el.dataset && el.dataset.guide && el.getBoundingClientRect().height > 0)
            found.push([el.dataset.guide, el.textContent.replace(/\s+/g, ' ').trim()]);
          if (el.shadowRoot) walk(el.shadowRoot);
        }
      })(document);
      return found; }""")


def caption_mismatches(page, key: str, changed: bool) -> list[str]:
    """The caption shown against the figure and a fresh simulation of the URL's state."""
    shown = _caption(page)
    q = dict(parse_qsl(page.evaluate("() => location.search").lstrip("?")))
    if q.get("figure") != key:
        return [f"URL figure={q.get('figure')!r}, expected {key!r}"]
    if [k for k, _ in shown] != [key]:
        return [f"captions shown {shown!r}, expected {key!r}"]
    text = shown[0][1]
    f = next(f for f in FIGURES if f.key == key)
    bad = [] if text.startswith(f.title) else [f"caption {text[:60]!r}… is not {f.title!r}"]
    scen, _ = url_state("?" + "&".join(f"{k}={v}" for k, v in q.items()))
    o = f.observer
    sim, d = tm.simulate(scen.replace(observer=o)), scen.design(o)
    m = sim.metrics
    after = (sim.t >= scen.disturbance_time) & (sim.t <= scen.disturbance_time + 5.0)
    design = [d.K, d.H] if o == "fast" else [d.r, d.gamma[3]]
    want = design + [m["overshoot"], m["settling_time"], m["dip"], m["recovery_time"],
                     5.0, float(np.min(sim.T_M[after]))]
    here = re.search(r"here: (.*?)(?:changed since|$)", text)
    if here is None:
        return bad + [f"no numbers in the caption {text!r}"]
    why = numbers_differ(re.sub(r"γ_4|T_M", "", here.group(1)), want)
    if why:
        bad.append(f"caption numbers: {why}")
    if ("changed since the figure" in text) != changed:
        bad.append(f"caption {text!r}: changed = {changed}")
    return bad


def _check(page, key, changed=False):
    bad = wait_settled(lambda: caption_mismatches(page, key, changed)
                       or screen_mismatches(page))
    assert not bad, "\n".join(bad)


def test_following_the_paper_in_the_browser(page):
    _open(page)
    assert _caption(page) == []
    page.locator("select").filter(has_text="Fig. 14(a)").select_option("Fig. 14(a): fast observer, R0 = 0.2")
    _check(page, "14a")
    next_ = page.get_by_role("button", name="Next ›")
    for key in ORDER[1:]:                  # the caption of each; the whole screen of two
        next_.click()
        if key in ("14d", "15d"):
            _check(page, key)
        else:
            bad = wait_settled(lambda: caption_mismatches(page, key, False))
            assert not bad, "\n".join(bad)
    assert next_.is_disabled()
    page.get_by_role("button", name="‹ Previous").click()
    _check(page, "15c")
    _press(page, "Load inertia error")                 # away from the figure: listed
    _check(page, "15c", changed=True)
    assert "Load inertia error" in _caption(page)[0][1]
    page.get_by_role("button", name="Back to the figure").click()
    _check(page, "15c")
    assert page.errors == []


def test_a_link_to_a_figure_keeps_its_other_fields(page):
    _open(page, "?figure=14d&inertia_ratio=5&view=fast&err_JL=0.3")
    _check(page, "14d", changed=True)
    text = _caption(page)[0][1]
    assert "Load inertia error +30 % (figure: +20 %)" in text and "Inertia ratio" not in text
    _open(page, "?figure=16z")
    assert wait_until(lambda: any("figure" in a and "14a" in a for a in _read(page)["alerts"]),
                      TIMEOUT_S)
    assert _caption(page) == []
