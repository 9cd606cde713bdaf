"""The machine itself (issue 14, item 5): motor – shaft – load and the observer's loop, animated
in the browser from the simulated ω_M, ω_L and twist θ, with a time cursor shared with the
speed and torque plots.

In-process: the frames (the motor angle of an analytic speed; the twist against the speeds'
integrals), the twist's drawing scale, the schematic's numbers against the paper's design
quantities, and the player's wiring (nothing of it synchronised or watched on the server).
In the browser: what the drawing and its readout show after a keyboard scrub, a tap on a plot,
play and pause (no websocket message meanwhile), a parameter change and the switch, against a
fresh simulation of the page's URL; its layout on a projector, a desktop and a phone.
"""
from __future__ import annotations

import functools
import math
import re

import numpy as np
import pytest
from conftest import wait_until
from scipy.integrate import cumulative_trapezoid

import twomass as tm
from test_app_screen import (TIMEOUT_S, VIEWPORTS, _open, _press, _url,  # noqa: F401
                             screenshot_dir, url_state, wait_settled)
from twomass_app.compare_view import CompareView
from twomass_app.compute import compute, twist_scale
from twomass_app.layout import STICKY_CSS
from twomass_app.machine import FRAME_COLUMNS, frames
from twomass_app.state import DashboardState
from twomass_app.store import Store


# -- the frames ----------------------------------------------------------------------------
def _signals(t, omega_M, theta=None):
    z = np.zeros_like(t)
    return {"t": t, "omega_M": omega_M, "omega_L": z, "T_M": z, "T_s": z, "d_hat": z,
            "omega_ref": z, "theta": z if theta is None else theta}


def test_motor_angle_of_an_analytic_speed():
    # ω_M = cos t on [0, 10] (2001 samples, h = 0.005): θ_M = sin t. The trapezoidal rule errs
    # by at most t_end h² max|ω_M''| / 12 = 10 · 0.005² · 1 / 12 = 2.1e-5 at the end; float32
    # storage adds at most 2^-24 |θ_M| < 6e-8.
    t = np.linspace(0.0, 10.0, 2001)
    fr = frames(_signals(t, np.cos(t)))
    assert tuple(fr) == FRAME_COLUMNS and all(v.dtype == np.float32 for v in fr.values())
    err = np.abs(fr["phi_M"].astype(float) - np.sin(t))
    assert err.max() <= 10 * 0.005 ** 2 / 12 + 6e-8
    assert err.max() > 1e-7                  # (the rule's error is there: not the exact sine)
    # a constant speed 2 rad/s is integrated exactly: θ_M = 2 t
    fr = frames(_signals(t, np.full_like(t, 2.0)))
    assert np.allclose(fr["phi_M"], 2 * t, rtol=2 ** -23, atol=0)


@pytest.mark.parametrize("observer", ["fast", "slow"])
def test_twist_is_the_integral_of_the_speed_difference(observer):
    """θ' = ω_M − ω_L (Fig. 3): the recorded twist equals the trapezoidal integral of the
    recorded speeds' difference, to the rule's error t_end h² max|θ'''| / 12 (θ''' from the
    samples' third differences: at most ~1.3e-4 here; the bound is doubled for the kinks at the
    limiter's and the backlash's switches, where θ''' jumps)."""
    s = tm.Scenario(observer=observer)
    sim = tm.simulate(s)
    h = sim.t[1] - sim.t[0]
    d = sim.omega_M - sim.omega_L
    third = np.max(np.abs(np.diff(d, 2))) / h ** 2          # max |θ'''| ≈ max |Δ²(ω_M − ω_L)| / h²
    bound = 2 * s.t_end * h ** 2 * third / 12
    integral = cumulative_trapezoid(d, sim.t, initial=0.0)
    assert np.max(np.abs(integral - sim.theta)) <= bound
    fr = frames({c: getattr(sim, c) for c in ("t", "omega_M", "omega_L", "T_M", "T_s", "d_hat",
                                               "theta")})
    phi_L = fr["phi_M"].astype(float) - fr["theta"].astype(float)
    assert np.max(np.abs(phi_L - cumulative_trapezoid(sim.omega_L, sim.t, initial=0.0))) \
        <= bound + 1e-5                                        # (+ float32 of |θ_M| ≤ 70 rad)


@pytest.mark.parametrize("max_twist, scale", [
    (0.9, 1.0), (math.pi / 3, 1.0),          # drawn at 60° or more: to scale
    (0.5, 2.0),                              # (π/3)/0.5 = 2.09 -> 2
    (0.2, 5.0),                              # 5.24 -> 5
    (0.05, 20.0),                            # 20.9 -> 20
    (0.01, 100.0),                           # 104.7 -> 100
    (math.pi / 3 / 50, 50.0),                # exactly 50
    (1e-4, 10000.0),                         # 10472 -> 10000
    (0.0, 1.0), (math.nan, 1.0), (math.inf, 1.0)])
def test_twist_scale_is_the_largest_round_enlargement_to_sixty_degrees(max_twist, scale):
    assert twist_scale(max_twist) == scale


def test_schematic_numbers_are_the_papers_quantities():
    # default state: R0 = 1, J_M + J_L = 1, K_s = 1 -> nominal J_M0 = J_L0 = 0.5; errors
    # +10 % (J_M), +20 % (J_L), -10 % (K_s) -> real 0.55, 0.6, 0.9. Fast: ω_o = 20 ω_r with
    # ω_r = √(K_s (J_M + J_L) / (J_M J_L)) = √(1 · 1 / 0.25) = 2 rad/s (eq. 3) -> 40 rad/s;
    # T_M = K u + (1 − K) d̂ (eq. 6); slow: full compensation with J_n = r J_M0, r = p = 1 + R0
    # = 2 (eq. 38).
    res = compute(DashboardState())
    f, s = res.machine["fast"], res.machine["slow"]
    for m in (f, s):
        assert (m["J_M"], m["J_L"]) == pytest.approx((0.55, 0.6), rel=1e-15)
        assert m["K_s"] == pytest.approx(0.9, rel=1e-15)
        assert m["backlash"] == 0.01 and m["torque_limit"] == 1.2 and m["ref_step"] == 1.0
    assert f["a"] == pytest.approx(tm.Scenario().design().K, rel=1e-15)
    assert f["a"] + f["b"] == pytest.approx(1.0, abs=1e-15)
    assert f["J_n"] == pytest.approx(0.5, rel=1e-15) and f["omega_o"] == pytest.approx(40.0)
    assert (s["a"], s["b"]) == (1.0, 1.0) and s["J_n"] == pytest.approx(1.0, rel=1e-15)
    # the largest twist of the default run (~0.77 rad fast, ~0.88 slow) is drawn to scale. A
    # stiff shaft (real K_s = 900 N m/rad) twists by b + T_s/K_s: at most 0.01 + 1.2/900 =
    # 0.01133 rad (|T_s| ≤ the torque limit in steady state), at least 0.01 + 0.5/900 = 0.01056
    # (carrying the 0.5 N m load step): (π/3)/max|θ| is in [92.4, 99.2] -> drawn ×50
    assert f["twist_scale"] == s["twist_scale"] == 1.0
    stiff = compute(DashboardState(K_s=1000.0)).machine["fast"]
    assert stiff["twist_scale"] == 50.0 and stiff["K_s"] == pytest.approx(900.0)
    assert compute(DashboardState(torque_limit=math.inf)).machine["slow"]["torque_limit"] == -1
    assert f["diverged_at"] == -1.0
    # a sampled fast loop at T = 0.05 s without a torque limit diverges (shared README: fast
    # observer stable up to T = 0.03 s at R0 = 1); the drawing says when
    unstable = tm.Scenario(sample_time=0.05, torque_limit=math.inf)
    when = compute(DashboardState(sample_time=0.05, torque_limit=math.inf)).machine["fast"][
        "diverged_at"]
    assert 0 < when < unstable.t_end and when == tm.simulate(unstable).diverged_at


# -- the player's wiring -------------------------------------------------------------------
def test_the_player_is_not_synchronised_and_follows_the_results():
    st = Store(query="machine=on")
    c = CompareView(st)
    for column in c.columns.values():
        column.show_time()
    p = c.player
    assert p is not None
    models = [p.button, p.slider, p.rate, *p.spans]
    assert all(m.syncable is False for m in models)
    # nothing on the server listens to them: a value a client sends changes nothing
    assert all(not m._callbacks and not m._event_callbacks for m in models)
    assert p.slider.js_property_callbacks and p.button.js_event_callbacks
    for o, column in c.columns.items():
        figs = column.figs
        assert [s.name for s in figs.speed.center if s.name and "cursor" in s.name] == \
            [f"time_cursor_{o}_speed"]
        assert [s.name for s in figs.torque.center if s.name and "cursor" in s.name] == \
            [f"time_cursor_{o}_torque"]
        assert column.boxes["time"].objects[0] is column.machine.layout
        assert "theta" not in figs.time.data              # (the plots' source: drawn lines only)
        sim = tm.simulate(tm.Scenario(observer=o))
        got = column.machine.frames.data
        assert np.array_equal(got["theta"], sim.theta.astype(np.float32))
        assert np.array_equal(got["omega_L"], sim.omega_L.astype(np.float32))
    assert p.slider.end == 50.0
    asks = p.asks
    st.apply({"t_end": 20.0, "disturbance_time": 10.0})
    assert p.slider.end == 20.0 and p.asks > asks
    assert c.columns["fast"].machine.frames.data["t"][-1] == 20.0
    assert STICKY_CSS in c.machine_bar.stylesheets            # the player stays in view
    st.apply({"machine": "off"})
    assert STICKY_CSS not in c.machine_bar.stylesheets        # the switch alone scrolls away
    assert not c.columns["slow"].machine.layout.visible
    assert not c.player_row.visible
    st.apply({"inertia_ratio": 2.0})                  # hidden: not sent
    assert c.columns["fast"].machine.info.data["J_L"][0] != pytest.approx(2 / 3 * 1.2)
    st.apply({"machine": "on"})                       # shown again: the current run
    assert c.columns["fast"].machine.info.data["J_L"][0] == pytest.approx(2 / 3 * 1.2)
    assert c.player_row.visible
    c.columns["fast"].tabs.active = 1                 # the cursor's plots are not shown
    assert not c.player_row.visible


def test_machine_link_values():
    assert Store(query="machine=on").state.machine == "on"
    bad = Store(query="machine=yes&err_JL=0.3")
    assert bad.state.machine == "off" and bad.state.err_JL == 0.3
    assert bad.notices == ["In the link: machine='yes' is not one of off, on; using the default"]


# -- in the browser ------------------------------------------------------------------------
#: What the page shows of the machines: per observer the drawing's moving parts, the readout
#: and the drawing's box; the player's slider; the cursors' locations.
_SHOWN = r"""() => {
  function deep(root, sel) { const h = root.querySelector(sel); if (h) return h;
    for (const el of root.querySelectorAll('*')) if (el.shadowRoot) {
      const x = deep(el.shadowRoot, sel); if (x) return x; }
    return null; }
  const out = {};
  for (const o of ['fast', 'slow']) {
    const svg = deep(document, 'svg[data-machine=' + o + ']');
    const box = deep(document, '[data-readout=' + o + ']');
    if (!svg || !box) { out[o] = null; continue; }
    const part = p => svg.querySelector('[data-part="' + p + '"]');
    const q = {};
    for (const el of box.querySelectorAll('[data-q]')) q[el.dataset.q] = el.textContent;
    const b = svg.getBoundingClientRect(), text = svg.querySelector('text');
    out[o] = {motor: part('motor-spokes').getAttribute('transform'),
              load: part('load-spokes').getAttribute('transform'),
              ghost: part('ghost').getAttribute('transform'),
              dash: part('spring').getAttribute('stroke-dasharray'),
              gap: part('gap-label').getAttribute('visibility'),
              limit: part('limit-box').getAttribute('stroke'), q,
              box: [b.left, b.top, b.width, b.height],
              font: parseFloat(getComputedStyle(text).fontSize)
                    * Math.min(b.width / 600, b.height / 345)};
  }
  const d = Bokeh.documents[0], s = d.get_model_by_name('machine_time');
  out.slider = s ? {value: s.value, start: s.start, end: s.end} : null;
  out.spans = [];
  for (const o of ['fast', 'slow']) for (const f of ['speed', 'torque']) {
    const m = d.get_model_by_name('time_cursor_' + o + '_' + f);
    out.spans.push(m ? m.location : null); }
  return out; }"""


@functools.lru_cache(maxsize=16)
def _run(scen: tm.Scenario):
    """A fresh simulation of ``scen`` and its angles (scipy's trapezoid: not the app's)."""
    sim = tm.simulate(scen)
    phi = cumulative_trapezoid(sim.omega_M, sim.t, initial=0.0)
    room = (math.pi / 3) / np.nanmax(np.abs(sim.theta))        # (NaN once diverged)
    scale = 1.0 if room <= 1 else max(m * 10.0 ** e for e in range(-3, 8) for m in (1, 2, 5)
                                      if m * 10.0 ** e <= room)
    return sim, phi, scale


def _f32(v):
    return np.asarray(v, dtype=np.float32).astype(float)


def _shown_number(text: str) -> float:
    return float(text.replace("\u2212", "-"))


def _rotation(transform: str) -> float:
    return float(re.search(r"rotate\(([-+0-9.e]+)\)", transform).group(1))


def machine_mismatches(shown: dict, search: str) -> list[str]:
    """What the drawings show at the slider's time that a fresh simulation of the URL's state
    does not give (readout to its 4 significant digits, angles to 0.05°)."""
    if shown.get("slider") is None:
        return ["no player"]
    x = shown["slider"]["value"]
    scen, _ = url_state(search)
    bad = []
    for o in ("fast", "slow"):
        m = shown.get(o)
        if m is None:
            bad.append(f"{o}: no drawing")
            continue
        sim, phi, scale = _run(scen.replace(observer=o))
        t = _f32(sim.t)

        def at(v):
            return float(np.interp(x, t, _f32(v)))
        want = {c: at(getattr(sim, c)) for c in ("omega_M", "omega_L", "theta", "T_s", "T_M",
                                                 "d_hat")}
        if m["q"]["t"] != f"{x:.2f}":
            bad.append(f"{o}: t shown {m['q']['t']}, cursor at {x}")
        for c, v in want.items():
            got = m["q"].get(c, "")
            try:
                ok = (got == "\u2014" if not math.isfinite(v) else
                      abs(_shown_number(got) - v) <= 5e-4 * abs(v) + 6e-5)
            except ValueError:
                ok = False
            if not ok:
                bad.append(f"{o}: {c} shown {got!r}, simulated {v:.6g} at t = {x}")
        p, th = at(phi), want["theta"]
        if not (math.isfinite(p) and math.isfinite(th)):        # diverged: said, not drawn
            if not m["q"].get("state", "").startswith(
                    f"the run diverged at t = {sim.diverged_at:.2f} s"):
                bad.append(f"{o}: state {m['q'].get('state')!r} at t = {x}, diverged at "
                           f"{sim.diverged_at}")
            continue
        for name, angle in (("motor", p), ("ghost", p), ("load", p - scale * th)):
            got = _rotation(m[name])
            if abs(got - (-math.degrees(angle))) > 0.05:
                bad.append(f"{o}: {name} turned {got:.3f}°, simulated {-math.degrees(angle):.3f}°")
        gap = abs(th) <= scen.backlash
        if (m["gap"] == "visible") != gap or (m["dash"] != "none") != gap:
            bad.append(f"{o}: backlash gap drawn {m['gap']}, |θ| = {abs(th):.4g}")
        sat = abs(want["T_M"]) >= scen.torque_limit * (1 - 1e-6)
        if (m["limit"] == "#c00000") != sat:
            bad.append(f"{o}: limiter drawn {m['limit']}, |T_M| = {abs(want['T_M']):.6g}")
        state = m["q"].get("state", "")
        if ("backlash gap" in state) != gap or ("torque at its limit" in state) != sat:
            bad.append(f"{o}: state {state!r}")
    if any(s is None or abs(s - x) > 1e-9 for s in shown["spans"]):
        bad.append(f"cursors at {shown['spans']}, slider at {x}")
    return bad


#: The text of the element that has the keyboard focus, through the shadow roots.
_FOCUSED = """() => { let a = document.activeElement;
  while (a && a.shadowRoot && a.shadowRoot.activeElement) a = a.shadowRoot.activeElement;
  return a ? a.textContent.trim() : null; }"""


def _shown(page):
    return page.evaluate(_SHOWN)


def _settled(page, what: str):
    bad = wait_settled(lambda: machine_mismatches(_shown(page), page.evaluate(
        "() => location.search")))
    assert not bad, f"after {what}:\n  " + "\n  ".join(bad)


def _frames(page, n=10):
    """Wait ``n`` animation frames of the page (what a running animation would draw in)."""
    page.evaluate("""(n) => new Promise(r => { const f = () => --n ? requestAnimationFrame(f)
                                                 : r(); requestAnimationFrame(f); })""", n)


@pytest.mark.browser
@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
def test_the_machine_follows_the_cursor_the_plots_and_the_parameters(page):
    sent = []
    page.on("websocket", lambda ws: ws.on("framesent", lambda payload: sent.append(payload)))
    _open(page, "?machine=on")
    assert _url(page).get("machine") == "on"
    _settled(page, "opening ?machine=on")                 # t = 0: in the gap, at the limit
    assert _shown(page)["fast"]["q"]["state"] == "shaft in the backlash gap; torque at its limit"
    handle = page.locator(".bk-input-group", has=page.locator(
        ".bk-slider-title", has_text="time cursor")).locator(".noUi-handle")
    handle.focus()
    handle.press("End")
    assert wait_until(lambda: _shown(page)["slider"]["value"] == 50.0, TIMEOUT_S)
    _settled(page, "End on the time slider")
    handle.press("Home")
    for _ in range(3):
        handle.press("ArrowRight")
    assert wait_until(lambda: abs(_shown(page)["slider"]["value"] - 0.15) < 1e-9, TIMEOUT_S)
    _settled(page, "Home and three steps")
    # a tap on a plot moves the cursor there; a tap further right, later
    fig = page.locator(".bk-Figure").first
    fig.scroll_into_view_if_needed()
    b = fig.bounding_box()
    page.mouse.click(b["x"] + 0.35 * b["width"], b["y"] + 0.5 * b["height"])
    assert wait_until(lambda: _shown(page)["slider"]["value"] > 1.0, TIMEOUT_S)
    t1 = _shown(page)["slider"]["value"]
    _settled(page, "a tap on the speed plot")
    page.mouse.click(b["x"] + 0.6 * b["width"], b["y"] + 0.5 * b["height"])
    assert wait_until(lambda: _shown(page)["slider"]["value"] > t1 + 5, TIMEOUT_S)
    _settled(page, "a second tap")
    # play: the cursor runs; not a message goes to the server meanwhile; pause stops it
    before, t2 = len(sent), _shown(page)["slider"]["value"]
    page.get_by_role("button", name="▶ Play").click()
    assert wait_until(lambda: _shown(page)["slider"]["value"] > t2 + 0.5, TIMEOUT_S)
    page.keyboard.press("Space")          # the button keeps the focus through its new label
    assert wait_until(lambda: page.get_by_role("button", name="▶ Play").count() == 1, TIMEOUT_S)
    t3 = _shown(page)["slider"]["value"]
    assert t3 < 49                        # paused by the key, not stopped at the end (t = 50)
    assert page.evaluate(_FOCUSED) == "▶ Play"
    _frames(page)
    assert _shown(page)["slider"]["value"] == t3
    assert sent[before:] == []
    _settled(page, "play and pause")
    # a parameter change: the same cursor shows the new run
    _press(page, "Inertia ratio")
    assert wait_until(lambda: _url(page).get("inertia_ratio") not in (None, "1"), TIMEOUT_S)
    _settled(page, "a key press on R0")
    # the switch hides the drawings and the player, and shows them drawn again
    page.get_by_role("button", name="machine hidden").click()
    assert wait_until(lambda: _url(page).get("machine") == "off"
                      and _shown(page)["fast"]["box"][3] == 0, TIMEOUT_S)
    assert not page.get_by_role("button", name="▶ Play").is_visible()
    page.get_by_role("button", name="show the machine (animated)").click()
    assert wait_until(lambda: (_shown(page)["fast"] or {"box": [0] * 4})["box"][3] > 0, TIMEOUT_S)
    _settled(page, "the machine hidden and shown again")
    # a run that diverges: up to the divergence drawn, after it said
    _open(page, "?machine=on&sample_time=0.05&torque_limit=off")
    handle.focus()
    handle.press("End")
    assert wait_until(lambda: _shown(page)["slider"]["value"] == 50.0, TIMEOUT_S)
    _settled(page, "End on a diverged run")
    assert _shown(page)["fast"]["q"]["omega_L"] == "\u2014"
    handle.press("Home")
    _settled(page, "Home on a diverged run")
    assert page.errors == []


@pytest.mark.browser
@pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")
@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_the_machine_fits_every_screen(new_page, screenshot_dir, viewport):
    """Both drawings whole and legible (drawn text ≥ 10 px), side by side on a wide screen and
    one above the other on a phone, the play button a 40 px touch target there, no sideways
    scroll; a screenshot of each."""
    w, h = VIEWPORTS[viewport]
    phone = w < 700
    pg = new_page({"width": w, "height": h}, has_touch=phone, is_mobile=phone)
    _open(pg, "?machine=on&inertia_ratio=5")
    _settled(pg, f"opening at {viewport}")
    shown = _shown(pg)
    f, s = shown["fast"]["box"], shown["slow"]["box"]
    assert pg.evaluate("document.documentElement.scrollWidth") <= w
    for box in (f, s):
        assert box[0] >= 0 and box[0] + box[2] <= w + 0.5 and box[2] >= 0.8 * 370
    if phone:
        assert s[1] >= f[1] + f[3]                    # one above the other
    else:
        assert f[0] + f[2] <= s[0] and f[1] < s[1] + s[3] and s[1] < f[1] + f[3]  # side by side
    assert min(shown["fast"]["font"], shown["slow"]["font"]) >= 10
    play = pg.get_by_role("button", name="▶ Play").bounding_box()
    assert play["height"] >= (40 if phone else 24)
    pg.locator("svg[data-machine=fast]").scroll_into_view_if_needed()
    _frames(pg, 2)
    pg.screenshot(path=str(screenshot_dir / f"{viewport}_machine.png"))
    assert pg.errors == []
