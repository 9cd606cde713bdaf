"""A/B: pin a run (issue 14, item 6): it stays on the plots while the parameters change.

In-process: the pinned run's sources against fresh simulations and loops of the pinned
scenario (every sample shown is a sample of the simulation; the frequency responses are
the loops' on the same grid), the line that lists what differs, unpinning, a crafted click on
the disabled Unpin. In the browser: Pin, a key press, the line and the link, and the link
opened in a fresh page draws the same pinned run.
"""
from __future__ import annotations

import math
from urllib.parse import parse_qsl

import numpy as np
from conftest import wait_until

import twomass as tm
from test_app_screen import TIMEOUT_S, _open, _press, _url, screen_mismatches, wait_settled
from twomass_app.compare_view import CompareView
from twomass_app.compute import frequency_grid
from twomass_app.state import parse_pin
from twomass_app.store import Store


def pinned_mismatches(pinned_time: dict, pinned_freq: dict, scen: tm.Scenario, o: str):
    """What differs between a pinned run's source data and a fresh computation of ``scen``."""
    bad = []
    sim = tm.simulate(scen.replace(observer=o))
    t = np.asarray(pinned_time["t"], dtype=float)
    if t.size < 100:
        return [f"{o}: {t.size} pinned samples"]
    idx = np.searchsorted(sim.t, t)
    if not np.array_equal(sim.t[np.clip(idx, 0, sim.t.size - 1)], t):
        bad.append(f"{o}: pinned times are not the simulation's samples")
    else:
        for col in ("omega_L", "T_M"):
            got = np.asarray(pinned_time[col], dtype=float)
            if not np.allclose(got, getattr(sim, col)[idx], rtol=1e-6, atol=1e-6):
                bad.append(f"{o}: pinned {col} differs from the simulation")
    w = np.asarray(pinned_freq["w"], dtype=float)
    loop = tm.sampled.discrete_or_continuous(scen.replace(observer=o))
    if not np.allclose(w, frequency_grid(scen)[:w.size], rtol=1e-6):
        bad.append(f"{o}: pinned ω grid differs")
    fr = loop.frequency_response(w, ("plant_observed", "ref_to_omega_L"))
    for col, name in (("obs_db", "plant_observed"), ("ref_db", "ref_to_omega_L")):
        want = 20 * np.log10(np.abs(fr[name]))
        if not np.allclose(np.asarray(pinned_freq[col], dtype=float), want, rtol=1e-5, atol=1e-4):
            bad.append(f"{o}: pinned {col} differs from the loop")
    return bad


def test_pin_draws_the_pinned_run_and_lists_what_differs():
    s = Store()
    c = CompareView(s)
    s.apply({"inertia_ratio": 0.2, "err_JL": 0.3})
    c.pin.buttons["Pin this run (A)"].clicks += 1
    assert s.state.pin == "inertia_ratio=0.2&err_JL=0.3"
    pinned = tm.Scenario(inertia_ratio=0.2, err_JL=0.3)
    for o in ("fast", "slow"):
        f = c.figs[o]
        assert not pinned_mismatches(f.pinned_time.data, f.pinned_freq.data, pinned, o)
    assert "the same parameters as now" in c.pin.text.object
    s.state.inertia_ratio = 2.0                    # the pinned run stays
    s.state.err_Ks = 0.05
    text = c.pin.text.object
    assert "Inertia ratio R0 = J_L/J_M 0.2 → 2" in text and "Shaft stiffness error -10 % → +5 %" in text
    assert "Load inertia error" not in text
    for o in ("fast", "slow"):
        f = c.figs[o]
        assert not pinned_mismatches(f.pinned_time.data, f.pinned_freq.data, pinned, o)
    c.pin.buttons["Unpin"].clicks += 1
    assert s.state.pin == "" and not c.figs["fast"].pinned_time.data["t"]
    assert c.pin.buttons["Unpin"].disabled and not c.pin.text.visible
    c.pin._unpin()                                   # a crafted click on the disabled button
    assert s.notices == ["Unpin: nothing is pinned: nothing was changed"]


def test_a_pin_by_link_is_drawn_and_a_bad_one_is_refused_with_the_rest_applied():
    s = Store(query="pin=inertia_ratio%3D5%26sample_time%3D0.02&err_JM=0")
    c = CompareView(s)
    fields, _ = parse_pin(s.state.pin)
    assert fields["inertia_ratio"] == 5.0 and fields["sample_time"] == 0.02
    assert s.state.err_JM == 0.0 and s.state.inertia_ratio == 1.0
    pinned = tm.Scenario(inertia_ratio=5.0, sample_time=0.02)
    for o in ("fast", "slow"):
        f = c.figs[o]
        assert not pinned_mismatches(f.pinned_time.data, f.pinned_freq.data, pinned, o)
    bad = Store(query="pin=view%3Dslow&err_JM=0")
    assert bad.state.pin == "" and bad.state.err_JM == 0.0
    assert any(n.startswith("In the link: pin:") and "'view'" in n for n in bad.notices)


_PINNED = """() => { const d = Bokeh.documents[0], out = {};
  for (const o of ['fast', 'slow']) {
    const t = d.get_model_by_name('pinned_time_' + o), f = d.get_model_by_name('pinned_freq_' + o);
    const arr = (s, c) => s && s.data[c] ? Array.from(s.data[c]) : [];
    out[o] = [{t: arr(t, 't'), omega_L: arr(t, 'omega_L'), T_M: arr(t, 'T_M')},
              {w: arr(f, 'w'), obs_db: arr(f, 'obs_db'), ref_db: arr(f, 'ref_db')}];
  }
  let line = null;
  (function walk(root) { for (const el of root.querySelectorAll('*')) {
    if (el.dataset && el.dataset.pin && el.getBoundingClientRect().height > 0)
      line = el.textContent.replace(/\\s+/g, ' ').trim();
    if (el.shadowRoot) walk(el.shadowRoot); } })(document);
  out.line = line;
  return out; }"""


def _browser_mismatches(page, scen):
    got = page.evaluate(_PINNED)
    bad = []
    for o in ("fast", "slow"):
        bad += pinned_mismatches(*got[o], scen, o)
    return bad


def test_pin_in_the_browser_and_its_link(page):
    _open(page, "?inertia_ratio=0.2")
    page.get_by_role("button", name="Pin this run (A)").click()
    assert wait_until(lambda: _url(page).get("pin") == "inertia_ratio=0.2", TIMEOUT_S)
    pinned = tm.Scenario(inertia_ratio=0.2)
    assert not wait_settled(lambda: _browser_mismatches(page, pinned))
    _press(page, "Load inertia error", times=2)
    assert wait_until(lambda: (page.evaluate(_PINNED)["line"] or "").endswith(
        f"Load inertia error +20 % → +{100 * float(_url(page)['err_JL']):.3g} %"), TIMEOUT_S)
    assert not wait_settled(lambda: _browser_mismatches(page, pinned) or screen_mismatches(page))
    link = page.evaluate("() => location.search")
    assert dict(parse_qsl(link.lstrip("?")))["pin"] == "inertia_ratio=0.2"
    _open(page, link)                                 # "A vs B" as a teacher sends it
    assert not wait_settled(lambda: _browser_mismatches(page, pinned) or screen_mismatches(page))
    assert "Load inertia error" in page.evaluate(_PINNED)["line"]
    page.get_by_role("button", name="Unpin").click()
    assert wait_until(lambda: _url(page).get("pin") == "", TIMEOUT_S)
    assert wait_until(lambda: page.evaluate(_PINNED)["line"] is None, TIMEOUT_S)
    assert math.isclose(float(_url(page)["inertia_ratio"]), 0.2)
    assert page.errors == []


def test_the_ranges_hold_the_pinned_run_too():
    """The speed and torque ranges are fitted to what is drawn: the current run and the pinned
    one. Pinned: a 2 rad/s speed step (its ω_L overshoots past 2.5 rad/s, its T_M reaches the
    1.2 N m limit); now: 1 rad/s (ω_L at most ~1.5)."""
    s = Store()
    c = CompareView(s)
    s.apply({"ref_step": 2.0})
    c.pin.buttons["Pin this run (A)"].clicks += 1
    s.apply({"ref_step": 1.0})
    pinned = [tm.simulate(tm.Scenario(ref_step=2.0, observer=o)) for o in ("fast", "slow")]
    top = max(float(np.max(r.omega_L)) for r in pinned)
    low_T = min(float(np.min(r.T_M)) for r in pinned)
    now = [tm.simulate(tm.Scenario(observer=o)) for o in ("fast", "slow")]
    assert top > max(float(np.max(r.omega_L)) for r in now) + 0.5   # (the case is telling)
    speed, torque = c.ranges.ranges["speed"], c.ranges.ranges["torque"]
    assert speed.end >= top and speed.reset_end >= top
    assert torque.start <= low_T
    c.pin.buttons["Unpin"].clicks += 1                 # unpinned: fitted to the run alone
    assert speed.end < top
