"""Keyboard and assistive technology (issue 14, item 9), read from the page.

- the Tab key cycles through the page and comes back: no trap, the tab headers in it (one
  stop per tab list, before its panels), no disabled slider, no plot canvas, every stop named;
- tab headers switch with the arrow keys, Home / End and Enter, and the screen follows;
- a focused control shows a focus ring of at least 2 px with at least 3:1 against white;
- every text on the page has a contrast of at least 4.5:1 with the colour behind it
  (3:1 for large text and one-glyph icons; WCAG 2.1, 1.4.3 and 1.4.11; disabled controls
  exempt);
- in every figure, two lines with the same dash pattern stay apart in colour (CIE76
  ΔE >= 12 in CIELAB) with normal vision and under a deuteranopia and a protanopia
  simulation (Machado, Oliveira and Fernandes 2009, severity 1, applied in linear RGB).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from conftest import wait_until

from test_app_screen import TIMEOUT_S, _open, _read, _tab, screen_mismatches, wait_settled

_FOCUSED = r"""() => {
  let a = document.activeElement;
  while (a && a.shadowRoot && a.shadowRoot.activeElement) a = a.shadowRoot.activeElement;
  if (!a || a === document.body) return null;
  const deep = n => n.nodeType === 3 ? n.textContent : n.nodeType !== 1 || n.tagName === 'STYLE'
      ? '' : [...(n.shadowRoot ? n.shadowRoot.childNodes : []), ...n.childNodes].map(deep).join(' ');
  let name = a.getAttribute('aria-label') || '';
  if (!name && a.labels && a.labels.length) name = a.labels[0].textContent;
  if (!name && a.closest('label')) name = a.closest('label').textContent;   // a wrapping label
  if (!name && (a.tagName === 'BUTTON' || a.getAttribute('role') === 'tab')) name = deep(a);
  const r = a.getBoundingClientRect();
  const st = getComputedStyle(a);
  return {tag: a.tagName, cls: String(a.className), role: a.getAttribute('role'),
          name: name.replace(/\s+/g, ' ').trim(), disabled: !!a.closest('[disabled]'),
          outline: [parseFloat(st.outlineWidth), st.outlineStyle, st.outlineColor],
          box: [r.left, r.top, r.width, r.height]};
}"""


def _focused(page):
    return page.evaluate(_FOCUSED)


def _key(f):
    return (f["tag"], f["cls"], f["name"], tuple(round(x) for x in f["box"][:2]))


def test_tab_cycles_through_the_page_with_every_stop_named(page):
    _open(page)
    stops = []
    for _ in range(250):
        page.keyboard.press("Tab")
        f = _focused(page)
        if f is None:                      # the document itself, between two rounds
            if stops:
                break
            continue
        if stops and _key(f) == _key(stops[0]):
            break
        stops.append(f)
    else:
        pytest.fail(f"no way back to the first stop in 250 presses: {[s['name'] for s in stops[-20:]]}")
    names = [s["name"] for s in stops]
    assert len(stops) < 120, len(stops)
    assert all(s["name"] for s in stops), [s for s in stops if not s["name"]]
    assert not any(s["disabled"] for s in stops), [s for s in stops if s["disabled"]]
    assert not any("bk-events" in s["cls"] or "bk-spin-btn" in s["cls"] for s in stops)
    tabs = [s["name"] for s in stops if s["role"] == "tab"]
    assert tabs == ["Compare", "Time responses", "Time responses"], tabs
    sliders = [s for s in stops if s["role"] == "slider"]
    assert len(sliders) >= 10 and "Load inertia error" in names
    # every stop shows a focus ring: at least 2 px, at least 3:1 against white
    for s in stops:
        width, style, color = s["outline"]
        rgb = [float(x) for x in color[color.index("(") + 1:color.index(")")].split(",")[:3]]
        assert width >= 2 and style != "none" and _contrast(rgb, (255, 255, 255)) >= 3.0, s
    # a tab list's header comes before its panels, as on screen
    assert names.index("Compare") < names.index("Gains, margins and metrics") < \
        names.index("Time responses")


def test_tab_headers_switch_from_the_keyboard(page):
    _open(page)
    page.locator(".bk-tab", has_text="Compare").first.focus()
    page.keyboard.press("ArrowRight")
    assert wait_until(lambda: page.get_by_role("button", name="Compute maps").is_visible(),
                      TIMEOUT_S)                   # the Robustness map tab is shown
    f = _focused(page)
    assert f["role"] == "tab" and f["name"] == "Robustness map"
    page.keyboard.press("Home")
    assert wait_until(lambda: (_focused(page) or {}).get("name") == "Compare", TIMEOUT_S)
    # an observer's sub-tabs: End goes to Stability in both columns (they follow each other)
    page.locator(".bk-tab", has_text="Time responses").first.focus()
    page.keyboard.press("End")
    assert wait_until(lambda: set(_read(page)["stability"]) == {"fast", "slow"}, TIMEOUT_S)
    page.keyboard.press("ArrowLeft")
    assert wait_until(lambda: (_focused(page) or {}).get("name") == "Coefficient diagram", TIMEOUT_S)
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("Enter")
    assert wait_until(lambda: (_focused(page) or {}).get("name") == "Time responses", TIMEOUT_S)
    assert not wait_settled(lambda: screen_mismatches(page))
    # every sub-tab visited has its data in the page (nothing still on its way when it closes)
    assert wait_until(lambda: page.evaluate("""() => { const d = Bokeh.documents[0];
        return ['freq', 'poles_real', 'cdm_a_real', 'open_loop'].every(k => ['fast', 'slow']
          .every(o => { const s = d.get_model_by_name(k + '_' + o);
            return s && Object.values(s.data).some(c => c.length > 0); })); }"""), TIMEOUT_S)
    assert page.errors == []


def _contrast(c1, c2) -> float:
    def lum(c):
        c = np.asarray(c[:3], dtype=float) / 255.0
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        return float(lin @ [0.2126, 0.7152, 0.0722])
    a, b = sorted((lum(c1), lum(c2)), reverse=True)
    return (a + 0.05) / (b + 0.05)


_TEXTS = r"""() => {
  const out = [];
  const parse = c => { const m = c.match(/rgba?\(([^)]+)\)/); if (!m) return null;
    const v = m[1].split(',').map(parseFloat); return v.length === 3 ? [...v, 1] : v; };
  const host = el => el.parentElement || (el.getRootNode() && el.getRootNode().host) || null;
  const behind = el => { for (let e = el; e; e = host(e)) {
      const c = parse(getComputedStyle(e).backgroundColor); if (c && c[3] > 0.5) return c; }
    return [255, 255, 255, 1]; };
  (function walk(root) { for (const el of root.querySelectorAll('*')) {
    if (el.shadowRoot) walk(el.shadowRoot);
    if (['STYLE', 'SCRIPT', 'CANVAS', 'svg', 'OPTION'].includes(el.tagName)) continue;
    const own = Array.from(el.childNodes).some(n => n.nodeType === 3 && n.textContent.trim());
    if (!own) continue;
    const r = el.getBoundingClientRect();
    if (r.width === 0 || r.height === 0) continue;
    if (el.closest('[disabled]') || el.closest('.bk-disabled')) continue;
    const st = getComputedStyle(el);
    if (st.visibility === 'hidden' || parseFloat(st.opacity) === 0) continue;
    out.push({text: el.textContent.trim().slice(0, 40), color: parse(st.color),
              bg: behind(el), px: parseFloat(st.fontSize), bold: parseInt(st.fontWeight) >= 700});
  } })(document);
  return out;
}"""


@pytest.mark.parametrize("query", ["", "?presentation=on"])
def test_text_contrast_is_at_least_4_5(page, query):
    _open(page, query)
    bad = []
    for t in page.evaluate(_TEXTS):
        if t["color"] is None:
            continue
        large = t["px"] >= 24 or (t["bold"] and t["px"] >= 18.66)
        icon = len(t["text"]) == 1 and not t["text"].isalnum()    # '⋯', '?': non-text, 3:1
        need = 3.0 if large or icon else 4.5
        c = _contrast(t["color"], t["bg"])
        if c < need:
            bad.append(f"{t['text']!r}: {c:.2f} (needs {need})")
    assert not bad, "\n".join(sorted(set(bad)))


# -- colour vision ----------------------------------------------------------------------------
#: Machado, Oliveira and Fernandes (2009), Table 1, severity 1.0, for linear RGB.
MACHADO = {
    "deuteranopia": np.array([[0.367322, 0.860646, -0.227968],
                              [0.280085, 0.672501, 0.047413],
                              [-0.011820, 0.042940, 0.968881]]),
    "protanopia": np.array([[0.152286, 1.052583, -0.204868],
                            [0.114503, 0.786281, 0.099216],
                            [-0.003882, -0.048116, 1.051998]]),
}


def _linear(rgb):
    c = np.asarray(rgb, dtype=float) / 255.0
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _lab(lin):
    """CIELAB (D65) of a linear sRGB colour."""
    M = np.array([[0.4124, 0.3576, 0.1805], [0.2126, 0.7152, 0.0722], [0.0193, 0.1192, 0.9505]])
    xyz = M @ np.clip(lin, 0, 1) / np.array([0.95047, 1.0, 1.08883])
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.array([116 * f[1] - 16, 500 * (f[0] - f[1]), 200 * (f[1] - f[2])])


def _hex(c: str):
    c = c.lstrip("#")
    return [int(c[i:i + 2], 16) for i in (0, 2, 4)]


_LINES = r"""() => { const out = {};
  for (const m of Bokeh.documents[0]._all_models.values()) {
    if (m.type !== 'Figure') continue;
    const lines = [];
    for (const r of m.renderers) {
      if (!r.name || !r.glyph || r.glyph.type !== 'Line') continue;
      const g = r.glyph;
      const color = typeof g.line_color === 'string' ? g.line_color
        : (g.line_color && g.line_color.value) || '';
      const dash = typeof g.line_dash === 'string' ? g.line_dash
        : JSON.stringify(g.line_dash && g.line_dash.value !== undefined ? g.line_dash.value : g.line_dash);
      lines.push([r.name, color, dash]);
    }
    if (lines.length > 1) out[m.title ? m.title.text : m.id] = lines;
  }
  return out; }"""


def test_lines_stay_apart_under_colour_blindness(page):
    _open(page)
    for sub in ("Frequency responses", "Poles", "Coefficient diagram", "Stability"):
        _tab(page, sub)
    assert wait_until(lambda: len(page.evaluate(_LINES)) >= 10, TIMEOUT_S)
    figures = page.evaluate(_LINES)
    bad = []
    named = {"black": "#000000"}
    for title, lines in figures.items():
        for (n1, c1, d1), (n2, c2, d2) in itertools.combinations(lines, 2):
            if d1 != d2:
                continue                        # told apart by the dash pattern
            l1, l2 = (_linear(_hex(named.get(c, c))) for c in (c1, c2))
            for vision, M in [("normal", np.eye(3)), *MACHADO.items()]:
                de = float(np.linalg.norm(_lab(M @ l1) - _lab(M @ l2)))
                if de < 12:
                    bad.append(f"{title}: {n1} {c1} vs {n2} {c2} ({d1}), {vision}: ΔE {de:.1f}")
    assert len(figures) >= 10, list(figures)
    assert not bad, "\n".join(bad)
