"""What a person sees: every table cell and control on the rendered page equals the computed value.

The other browser tests read ColumnDataSources; a source can hold new numbers while the screen
still shows old ones (Bokeh 3.9's DataTable is not redrawn when its row count is unchanged).
These tests read the DOM text (shadow roots included) after each kind of change a user makes,
and compare every number shown with what twomass's core computes for the state in the page's
URL, to the precision shown: a number printed with k decimals must lie within half a unit of
its last digit of the computed value.

The expected values come from the core (``Scenario.design``, ``Scenario.loop``,
``sampled_loop``, ``simulate``), never from the app's own tables.
"""
from __future__ import annotations

import json
import os
import math
import re
from pathlib import Path
from urllib.parse import parse_qsl

import control
import numpy as np
import pytest
from conftest import TIMEOUT_S, wait_until

import twomass as tm
from twomass_app.layout import DRAWER, NARROW_PX

pytestmark = [pytest.mark.browser,
              pytest.mark.filterwarnings("ignore::PendingDeprecationWarning")]


# -- reading the page ---------------------------------------------------------------------
#: JavaScript: ``all``, every element of the page, shadow roots included.
ALL_ELEMENTS_JS = r"""
  const all = [];
  (function walk(root) {
    for (const el of root.querySelectorAll('*')) {
      all.push(el);
      if (el.shadowRoot) walk(el.shadowRoot);
    }
  })(document);
"""

#: Every element of the page, shadow roots included, as {kind, ...} records a test can check.
_READ = r"""() => {""" + ALL_ELEMENTS_JS + r"""  const text = el => (el.textContent || '').replace(/\s+/g, ' ').trim();
  const tables = {};
  for (const el of all) {
    if (el.tagName === 'TABLE' && el.dataset.table) {
      tables[el.dataset.table] = Array.from(el.querySelectorAll('tbody tr'))
        .map(tr => Array.from(tr.children).map(text));
    }
  }
  const sliders = {};
  for (const el of all) {
    if (!(el.classList && el.classList.contains('bk-slider-title'))) continue;
    const t = text(el);
    const k = t.lastIndexOf(': ');
    const group = el.closest('.bk-input-group') || el.parentElement;
    const handle = group ? group.querySelector('.noUi-handle') : null;
    const disabled = group ? !!group.querySelector('[disabled], .noUi-target[disabled]') : false;
    sliders[k < 0 ? t : t.slice(0, k)] = {value: k < 0 ? null : t.slice(k + 2), disabled};
  }
  const inputs = {};
  for (const el of all) {
    if (el.tagName !== 'INPUT' || !el.closest) continue;
    const group = el.closest('.bk-input-group');
    if (el.type === 'checkbox') {
      const label = el.closest('label');
      inputs[label ? text(label) : el.id] = el.checked;
    } else if (group && el.type !== 'file') {
      const label = group.querySelector('label');
      if (label) inputs[text(label)] = el.value;
    }
  }
  const selects = {};
  for (const el of all) {
    if (el.tagName !== 'SELECT') continue;
    const group = el.closest('.bk-input-group');
    const label = group ? group.querySelector('label') : null;
    const opt = el.options[el.selectedIndex];
    selects[label ? text(label) : '?'] = opt ? text(opt) : null;
  }
  const alerts = all.filter(el => el.getAttribute && el.getAttribute('role') === 'alert')
    .filter(el => el.getBoundingClientRect().height > 0).map(text);
  const status = all.filter(el => el.getAttribute && el.getAttribute('role') === 'status')
    .filter(el => el.getBoundingClientRect().height > 0).map(text);
  const summary = all.filter(el => el.dataset && el.dataset.verdict === 'summary').map(text);
  const annotations = {};
  for (const el of all) {
    if (el.dataset && el.dataset.annotation && el.getBoundingClientRect().height > 0)
      annotations[el.dataset.annotation] = text(el);
  }
  const stability = {};
  for (const el of all) {
    if (el.dataset && el.dataset.stability && el.getBoundingClientRect().height > 0)
      stability[el.dataset.stability] = text(el);
  }
  return {tables, sliders, inputs, selects, alerts, status, summary, annotations, stability,
          url: location.search};
}"""

_NUMBER = re.compile(r"[-−]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+−]?\d+)?%?|∞")


def shown_numbers(text: str) -> list[tuple[float, float]]:
    """The numbers in a text with half a unit of their last shown digit: [(value, tolerance)]."""
    out = []
    for tok in _NUMBER.findall(text):
        if tok == "∞":
            out.append((math.inf, 0.0))
            continue
        pct = tok.endswith("%")
        t = tok.rstrip("%").replace("−", "-")
        mant, _, exp = t.lower().partition("e")
        decimals = len(mant.split(".")[1]) if "." in mant else 0
        ulp = 10.0 ** (int(exp or 0) - decimals)
        value = float(t)
        if pct:
            value, ulp = value / 100, ulp / 100
        out.append((value, ulp / 2))
    return out


def numbers_differ(text: str, expected) -> str | None:
    """Why ``text`` does not show the numbers ``expected`` (in order), or None."""
    got = shown_numbers(text)
    expected = [float(e) for e in expected]
    if len(got) != len(expected):
        return f"{text!r}: {len(got)} numbers shown, {len(expected)} computed {expected}"
    for (v, tol), e in zip(got, expected):
        if math.isinf(e) or math.isinf(v):
            if v != e:
                return f"{text!r}: shows {v}, computed {e}"
        elif abs(v - e) > tol * (1 + 1e-9) + 1e-12 * abs(e):
            return f"{text!r}: shows {v} (± {tol:g}), computed {e!r}"
    return None


# -- what the core computes for a state ----------------------------------------------------
def url_state(search: str) -> tuple[tm.Scenario, str]:
    """The Scenario (fast) and the view of a page's query."""
    q = dict(parse_qsl(search.lstrip("?"), keep_blank_values=True))
    view = q.pop("view", "both")
    q.pop("annotations", None)             # what only the page shows
    q.pop("figure", None)
    q.pop("presentation", None)
    q.pop("pin", None)
    q.pop("machine", None)
    kw = {}
    for k, v in q.items():
        if k in ("reference_path", "discretization"):
            kw[k] = v
        elif k in ("anti_windup", "computation_delay"):
            kw[k] = v == "true"
        elif k == "torque_limit" and v == "off":
            kw[k] = math.inf
        elif (k, v) in (("slow_r", "p"), ("fast_H", "cdm")):
            kw[k] = None
        else:
            kw[k] = float(v)
    return tm.Scenario(**kw), view


def _stable_windows(ss, discrete: bool) -> tuple[int, int, list]:
    """(P, Z, [(k_low, k_high), ...]) of the loop e -> ω_M given as a python-control state
    space: open-loop poles outside the stable region, closed-loop ones at gain 1, and the
    windows of gain factor k with a stable closed loop, from the eigenvalues of
    A - k B C / (1 + k D) on a 5 % grid of k in [1e-6, 1e6], each edge bisected to 1e-9. A
    window open at an end of the grid is unbounded there (k_low = 0, k_high = inf): as
    k -> 0 the PI's and the plant's integrators leave s = 0 as s^2 + k c (Kp s + KI) = 0,
    stable for every k > 0; as k -> inf two poles approach the antiresonance zeros ±jω_a of
    N_MM without crossing (Re s ~ 1/k), so outside the grid no eigenvalue's sign can be
    trusted and none is read."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))

    def outside(lam):
        return int(np.sum(np.abs(lam) > 1.0)) if discrete else int(np.sum(lam.real > 0.0))

    def stable(k):
        return outside(np.linalg.eigvals(A - k * (B @ C) / (1.0 + k * D[0, 0]))) == 0

    lam = np.linalg.eigvals(A)                   # the integrators: within rounding of s = 0 / z = 1
    scale = max(1.0, float(np.max(np.abs(lam))))
    P = (int(np.sum(np.abs(lam) > 1.0 + 1e-9)) if discrete
         else int(np.sum(lam.real > 1e-7 * scale)))
    Z = outside(np.linalg.eigvals(A - (B @ C) / (1.0 + D[0, 0])))
    ks = np.exp(np.arange(math.log(1e-6), math.log(1e6), math.log(1.05)))
    flags = [stable(k) for k in ks]

    def edge(a, b, rising):           # the stability changes between a and b
        for _ in range(60):
            m = math.sqrt(a * b)
            if stable(m) == rising:
                b = m
            else:
                a = m
        return math.sqrt(a * b)

    windows, start = [], (0.0 if flags[0] else None)
    for i in range(1, len(ks)):
        if flags[i] and not flags[i - 1]:
            start = edge(ks[i - 1], ks[i], True)
        elif flags[i - 1] and not flags[i]:
            windows.append((start, edge(ks[i - 1], ks[i], False)))
            start = None
    if start is not None:
        windows.append((start, math.inf))
    return P, Z, windows


def _db(k):
    return 20 * math.log10(k)


class Computed:
    """What the core computes for one scenario: designs, loops, margins, simulations."""

    def __init__(self, scen: tm.Scenario):
        self.scen = scen
        self.sampled = scen.sample_time > 0
        self.sim = {o: tm.simulate(scen.replace(observer=o)) for o in ("fast", "slow", "notch", "pi")}
        self.nyquist = {}                # observer -> P, Z, stable windows (gains())

    def loop(self, o):
        if self.sampled:
            return tm.sampled_loop(self.scen, o)
        return self.scen.loop(o)

    def gains(self, o) -> dict:
        """Row label -> (expected numbers of the value cell, check of the note cell or None)."""
        s, d = self.scen, self.scen.design(o)
        loop = self.loop(o)
        m = loop.margins()
        rows = {}
        if o == "fast":
            rows["K"] = [d.K]
            rows["H"] = [d.H]
            rows["R = J_L/J_M"] = [d.R]
            rows["ω_o"] = [s.fast_cutoff_ratio * s.nominal_plant().omega_r]     # eq. (3)
        elif o == "slow":
            rows["r"] = [d.r]
            rows["ω_o"] = [d.omega_o]
            rows["ω_c"] = [d.omega_c]
        elif o == "notch":
            # the rule, from the nominal plant: centre ω_r (eq. 3), -20 dB, ζ_p = 0.5
            P = s.nominal_plant()
            rows["notch centre ω_n"] = [math.sqrt(P.K_s * (1 / P.J_M + 1 / P.J_L))]
            rows["notch depth"] = [-20.0]
            rows["notch width ζ_p"] = [0.5]
        rows["Kp"], rows["KI"], rows["τ"] = [d.Kp], [d.KI], [d.tau]
        pi = s.design("pi")                       # the baselines' PI: γ_1 of J s² + Kp s + KI
        rows["γ nominal"] = list(d.gamma) if o in ("fast", "slow") else [pi.gamma[0]]
        rows["γ real loop"] = [] if self.sampled else list(s.loop(o).gamma)
        ss = loop.ss("open_loop") if self.sampled else control.ss(loop.tf("open_loop"))
        P, Z, windows = _stable_windows(ss, self.sampled)
        around = [w for w in windows if w[0] < 1.0 < w[1]]
        if Z == 0 and around:
            lo, hi = around[0]
            high = [math.inf] if math.isinf(hi) else [hi, _db(hi)]
            rows["gain margin"] = (([lo, _db(lo)] if lo > 0 else []) + high, [])
            rows["phase margin"] = ([m.phase_margin], [] if math.isinf(m.phase_margin)
                                    else [m.omega_phase])
        else:
            rows["gain margin"] = ([], [x for w in windows for x in w])
            rows["phase margin"] = ([], [] if math.isinf(m.phase_margin)
                                    else [m.phase_margin, m.omega_phase])
        rows["open-loop unstable poles"] = ([P, P - Z], [-1, Z])
        self.nyquist[o] = {"P": P, "Z": Z, "windows": windows,
                           "conditional": Z == 0 and bool(around) and around[0][0] > 0}
        me, pi = self.sim[o].metrics, self.sim["pi"].metrics
        rows["overshoot / settling"] = ([me["overshoot"], me["settling_time"]],
                                        [pi["overshoot"], pi["settling_time"]])
        rows["load dip / recovery"] = ([me["dip"], me["recovery_time"]],
                                       [pi["dip"], pi["recovery_time"]])
        rows["verdict"] = (loop.stable, float(max(loop.poles.real)), bool(me["stable"]),
                           self.nyquist[o]["conditional"])
        return rows


    def comparison(self):
        """``tm.compare_observers`` of the two simulations and the real loops' slowest poles."""
        return tm.compare_observers(self.sim["fast"].metrics, self.sim["slow"].metrics,
                                    float(max(self.loop("fast").poles.real)),
                                    float(max(self.loop("slow").poles.real)))

    def variants(self) -> dict:
        """Variant label -> the metrics shown per column (fast, slow, PI + notch, PI), simulated
        afresh."""
        if getattr(self, "_variants", None) is None:
            self._variants = self._simulate_variants()
        return self._variants

    def _simulate_variants(self) -> dict:
        s = self.scen
        rows = {"as set": s, "Yuki: H = √5": s.replace(fast_H=math.sqrt(5.0)),
                "I-P reference path": s.replace(reference_path="ip"),
                "anti-windup on": s.replace(anti_windup=True)}
        out = {}
        for label, v in rows.items():
            cells = []
            for o in ("fast", "slow", "notch", "pi"):
                m = tm.simulate(v.replace(observer=o)).metrics
                cells += [m["overshoot"], m["settling_time"], m["dip"], m["recovery_time"],
                          m["iae"], bool(m["stable"])]
            out[label] = cells
        return out


def variants_mismatches(rows, want: dict) -> list[str]:
    """Rows of the rendered Variants table against fresh simulations of each variant."""
    bad = []
    shown = {r[0]: r[1:] for r in rows if r}
    for label, cells in want.items():
        if label not in shown:
            bad.append(f"variants: row {label!r} missing ({list(shown)})")
            continue
        for k, (text, e) in enumerate(zip(shown[label], cells)):
            if isinstance(e, bool):
                if text != ("yes" if e else "NO"):
                    bad.append(f"variants: {label} column {k + 1} {text!r}, stable = {e}")
                continue
            why = numbers_differ(text, [e])
            if why:
                bad.append(f"variants: {label} column {k + 1} {why}")
    return bad


def gains_mismatches(rows, want: dict, o: str) -> list[str]:
    """Every difference between a rendered gains table and the computed values."""
    bad = []
    shown = {r[0]: r[1:] for r in rows if r}
    for label, exp in want.items():
        if label not in shown:
            bad.append(f"{o}: row {label!r} missing (rows: {list(shown)})")
            continue
        cells = shown[label]
        if label == "verdict":
            lin, max_re, nl, conditional = exp
            value, note = cells[0], cells[1] if len(cells) > 1 else ""
            if ("UNSTABLE" in value) == lin or "stable" not in value.lower():
                bad.append(f"{o}: verdict {value!r}, linear loop stable = {lin}")
            if ("conditionally stable" in value) != conditional:
                bad.append(f"{o}: verdict {value!r}, conditionally stable = {conditional}")
            why = numbers_differ(value.split("max Re")[-1], [max_re])
            if why:
                bad.append(f"{o}: verdict max Re {why}")
            if ("NOT stable" in note) == nl:
                bad.append(f"{o}: verdict {note!r}, nonlinear simulation stable = {nl}")
            continue
        if isinstance(exp, tuple):
            value_exp, note_exp = exp
            why = numbers_differ(cells[1], note_exp)
            if why:
                bad.append(f"{o}: {label} (PI) {why}")
        else:
            value_exp = exp
        why = numbers_differ(cells[0], value_exp)
        if why:
            bad.append(f"{o}: {label} {why}")
    return bad


def stability_mismatches(shown: dict, comp: Computed, view: str) -> list[str]:
    """The Stability tabs' words (where open) against python-control's state space of the
    open loop: the unstable open-loop poles P, the closed loop's Z and the stable gains."""
    bad = []
    for o, text in shown.items():
        if o not in _columns(view):
            bad.append(f"stability text of {o} shown in view {view}")
            continue
        comp.gains(o)
        ny = comp.nyquist[o]
        P, Z, windows = ny["P"], ny["Z"], ny["windows"]
        head = ("Open loop: no unstable poles" if P == 0 else
                f"Open loop: {P} unstable pole{'s' if P > 1 else ''}")
        if not text.startswith(head):
            bad.append(f"stability of {o}: {text[:80]!r}…, P = {P}")
        if Z:
            where = re.search(r"Closed loop: (\d+) unstable pole.*?\.(.*?)(?:□|○|Nyquist plot:)", text)
            if where is None or int(where.group(1)) != Z:
                bad.append(f"stability of {o}: {text!r}, Z = {Z}")
            elif numbers_differ(where.group(2), [x for w in windows for x in w]):
                bad.append(f"stability of {o}: windows "
                           f"{numbers_differ(where.group(2), [x for w in windows for x in w])}")
            continue
        lo, hi = [w for w in windows if w[0] < 1.0 < w[1]][0]
        if ny["conditional"]:
            m = re.search(r"may fall to (×\S+ \(\S+ %\)) or rise (without bound|×\S+)\.", text)
            want = [lo, 100 * lo] + ([] if math.isinf(hi) else [hi])     # "×0.0161 (1.61 %)"
            if m is None or numbers_differ(m.group(1) + " " + m.group(2), want):
                bad.append(f"stability of {o}: {text!r}, stable for {lo:.4g} < k < {hi:.4g}")
        elif math.isinf(hi) != ("Stable for every loop gain." in text):
            bad.append(f"stability of {o}: {text!r}, stable for k < {hi:.4g}")
        elif not math.isinf(hi):
            m = re.search(r"stays below (×\S+) \(the gain margin\)", text)
            if m is None or numbers_differ(m.group(1), [hi]):
                bad.append(f"stability of {o}: {text!r}, stable for k < {hi:.4g}")
    return bad


def annotation_mismatches(shown: dict, comp: Computed, view: str, on: bool) -> list[str]:
    """The speed plots' annotations in words against fresh simulations: the overshoot and the
    time of its peak, the ±2 % band, the settling time, the dip, the time of its lowest point
    and the recovery time (the peak and the low point found in the simulated ω_L)."""
    bad = []
    for o in ("fast", "slow", "notch", "pi"):
        text = shown.get(o)
        if not (on and o in _columns(view)):
            if text is not None:
                bad.append(f"annotations of {o} shown: {text!r} (annotations "
                           f"{'on' if on else 'off'}, view {view})")
            continue
        if text is None:
            bad.append(f"annotations of {o} not on the page ({list(shown)})")
            continue
        sim, s = comp.sim[o], comp.scen
        m, t, w = sim.metrics, np.asarray(sim.t), np.asarray(sim.omega_L)
        n = int(np.argmin(np.isfinite(w))) if not np.isfinite(w).all() else w.size
        t, w = t[:n], w[:n]                  # a run that diverged: the samples before
        pre = t < s.disturbance_time
        sr, sd = np.sign(s.ref_step), np.sign(s.disturbance_step)
        want = []
        if m["overshoot"] > 0 and s.ref_step != 0:        # the peak, marked where it is
            want += [m["overshoot"], t[pre][np.argmax(sr * w[pre])]]
        if s.ref_step != 0:                               # the band, and when it is entered
            want += [2.0] + ([m["settling_time"]] if math.isfinite(m["settling_time"]) else [])
        if m["dip"] > 0 and s.disturbance_step != 0:      # the dip's lowest point, recovery
            want += [m["dip"], t[~pre][np.argmin(sd * w[~pre])]]
            want += [m["recovery_time"]] if math.isfinite(m["recovery_time"]) else []
        why = numbers_differ(text.replace("±2 %", "±2"), want)
        if why:
            bad.append(f"annotations of {o}: {why}")
    return bad


def comparison_mismatches(rows, summary, comp: Computed) -> list[str]:
    """Every difference between the rendered comparison (its table and its summary line) and
    the metrics of fresh simulations of the state, compared by the core."""
    want = comp.comparison()
    if rows is None:
        return ["comparison table not on the page"]
    shown = {r[0]: r[1:] for r in rows if r}
    bad = [] if list(shown) == [v.label for v in want] else [
        f"comparison rows {list(shown)}, computed {[v.label for v in want]}"]
    for v in want:
        cells = shown.get(v.label)
        if cells is None or len(cells) < 5:
            continue
        for cell, e, o in ((cells[0], v.fast, "fast"), (cells[1], v.slow, "slow")):
            if math.isinf(e):
                why = None if cell in ("never", "∞") else f"{cell!r}, computed {e}"
            else:                     # the number, without its unit ("0.607 1/s")
                why = numbers_differ(cell.split(" ")[0], [e])
            if why:
                bad.append(f"comparison {v.label}, {o}: {why}")
        better = {"neither": "about equal"}.get(v.better, v.better)
        if (cells[2], cells[3]) != (better, v.how_much):
            bad.append(f"comparison {v.label}: shows {cells[2]!r}, {cells[3]!r}; computed "
                       f"{better!r}, {v.how_much!r}")
        if (v.better != "neither") != ("(eq." in cells[4]):
            bad.append(f"comparison {v.label}: reason {cells[4]!r} for {v.better!r}")
    n = len(want)
    for o in ("fast", "slow"):
        k = sum(v.better == o for v in want)
        if not any(f"{o} observer better on {k} of {n}" in line for line in summary):
            bad.append(f"summary {summary!r}: computed {o} better on {k} of {n}")
    return bad


def _slider(sliders, prefix):
    for k, v in sliders.items():
        if k.startswith(prefix):
            return v
    return None


def controls_mismatches(page_state, scen: tm.Scenario) -> list[str]:
    """Sliders, spinners and checkboxes against the state (disabled ones show the value in use)."""
    bad = []
    sliders, inputs = page_state["sliders"], page_state["inputs"]
    direct = {"Load inertia error": scen.err_JL, "Motor inertia error": scen.err_JM,
              "Shaft stiffness error": scen.err_Ks, "Backlash": scen.backlash,
              "Speed reference step": scen.ref_step, "Load torque step": scen.disturbance_step,
              "Load step time": scen.disturbance_time, "Simulated time": scen.t_end,
              "Fast observer cut-off": scen.fast_cutoff_ratio,
              "Controller sample time": scen.sample_time,
              "Inertia ratio R0": scen.inertia_ratio,
              "slow observer r": scen.design("slow").r,
              "fast design H": scen.design("fast").H}
    if math.isfinite(scen.torque_limit):
        direct["Torque limit"] = scen.torque_limit
    for prefix, want in direct.items():
        s = _slider(sliders, prefix)
        if s is None:
            bad.append(f"slider {prefix!r} not found ({list(sliders)})")
            continue
        why = numbers_differ(s["value"] or "", [want])
        if why:
            bad.append(f"slider {prefix!r}: {why}")
    # the typed entry beside each slider shows the same value (a model error in %)
    for prefix, want in direct.items():
        typed = [v for k, v in inputs.items() if k.startswith(prefix) and "type a value" in k]
        if len(typed) != 1:
            bad.append(f"typed entry of {prefix!r}: {len(typed)} found ({list(inputs)})")
            continue
        scale = 100.0 if prefix.endswith("error") else 1.0
        why = numbers_differ(typed[0], [want * scale])
        if why and not (typed[0] and float(typed[0]) == want * scale):
            bad.append(f"typed entry of {prefix!r}: {why}")
    for label, want in (("J_M + J_L (kg m²)", scen.J_total),
                        ("Shaft stiffness K_s (N m/rad)", scen.K_s),
                        ("Target γ1", scen.gamma1), ("Target γ2", scen.gamma2),
                        ("Target γ3", scen.gamma3)):
        got = inputs.get(label)
        if got is None or numbers_differ(got, [want]) and float(got) != want:
            bad.append(f"input {label!r} shows {got!r}, state {want!r}")
    return bad


def screen_mismatches(page, variants=False, controls=True) -> list[str]:
    """All differences between what the page shows and what the core computes for its URL.

    With ``variants`` the Variants table (its tab must be open) is checked too; without
    ``controls`` the controls are not (a phone's folded drawer holds none).
    """
    ps = page.evaluate(_READ)
    try:
        scen, view = url_state(ps["url"])
    except (ValueError, TypeError) as exc:
        return [f"URL {ps['url']!r} is not a valid state: {exc}"]
    comp = _computed(scen)
    bad = controls_mismatches(ps, scen) if controls else []
    for o in ("fast", "slow", "notch", "pi"):
        if o in _columns(view):
            rows = ps["tables"].get(f"gains-{o}")
            if rows is None:
                bad.append(f"gains-{o} table not on the page ({list(ps['tables'])})")
            else:
                bad += gains_mismatches(rows, comp.gains(o), o)
    bad += comparison_mismatches(ps["tables"].get("comparison"), ps["summary"], comp)
    bad += annotation_mismatches(ps["annotations"], comp, view,
                                 dict(parse_qsl(ps["url"].lstrip("?"))).get("annotations") != "off")
    bad += stability_mismatches(ps["stability"], comp, view)
    if variants:
        rows = ps["tables"].get("variants")
        bad += (["variants table not on the page"] if rows is None
                else variants_mismatches(rows, comp.variants()))
    return bad


_CACHE: dict = {}


def _columns(view: str) -> tuple:
    """The columns a view shows (written here from the URL's form: "both", or '+'-joined)."""
    return ("fast", "slow") if view == "both" else tuple(view.split("+"))


def _computed(scen) -> Computed:
    if scen not in _CACHE:
        _CACHE.clear()
        _CACHE[scen] = Computed(scen)
    return _CACHE[scen]


def wait_settled(mismatches, timeout=TIMEOUT_S):
    """Poll ``mismatches()`` (what differs) until it is empty (conftest.wait_until); return
    its last value."""
    last = []

    def none_left():
        last[:] = [mismatches()]
        return not last[0]
    wait_until(none_left, timeout)
    return last[0]


def assert_screen_matches(page, what: str):
    bad = wait_settled(lambda: screen_mismatches(page))
    assert not bad, f"after {what}:\n  " + "\n  ".join(bad)


class Checker:
    """Checks the screen after each step and reports every step's differences at the end."""

    def __init__(self, page):
        self.page, self.failures = page, []

    def __call__(self, what: str, variants=False):
        bad = wait_settled(lambda: screen_mismatches(self.page, variants))
        self.record(what, bad)

    def record(self, what, bad):
        if bad:
            self.failures.append(f"after {what}:\n    " + "\n    ".join(bad))

    def assert_clean(self):
        assert not self.failures, "\n".join(self.failures)


# -- the page -------------------------------------------------------------------------------


def _open(page, query=""):
    page.goto(f"{page.base}/app{query}")
    page.wait_for_function("""() => window.Bokeh && Bokeh.documents.length > 0
        && !!Bokeh.documents[0].get_model_by_name('page_built')
        && new URLSearchParams(location.search).has('view')""", timeout=TIMEOUT_S * 1000)


#: States a lecture or an engineer reaches by a link: the paper's presets, a sampled loop that
#: is unstable, a plant in physical units, a link with bad fields.
LINKS = {
    "paper R0=0.2": "?inertia_ratio=0.2",
    "paper R0=1": "",
    "paper R0=2": "?inertia_ratio=2",
    "paper R0=5": "?inertia_ratio=5",
    "sampled unstable": "?sample_time=0.05",
    "physical units": ("?J_total=2.5&K_s=4000&t_end=2&disturbance_time=1&ref_step=10"
                       "&disturbance_step=20&torque_limit=200"),
    "bad link": "?inertia_ratio=abc&err_JL=0.3&torque_limit=-3",
    "real drive": ("?shaft_damping=0.05&friction_M=0.02&friction_L=0.03&sample_time=0.05"
                   "&computation_delay=true&discretization=zoh&view=fast%2Bslow%2Bnotch"),
    "the baselines": "?view=notch%2Bpi&inertia_ratio=5",
}


@pytest.mark.parametrize("name", list(LINKS))
def test_a_fresh_link_shows_the_computed_values(page, name):
    _open(page, LINKS[name])
    assert_screen_matches(page, f"opening {name!r}")
    assert page.errors == []


def _handle(page, label):
    group = page.locator(".bk-input-group", has=page.locator(".bk-slider-title",
                                                             has_text=label))
    return group.locator(".noUi-handle")


def _press(page, label, key="ArrowRight", times=1):
    h = _handle(page, label)
    h.focus()
    for _ in range(times):
        h.press(key)


def _url(page):
    """The query the page shows now (``page.url`` follows ``replaceState`` only between calls)."""
    return dict(parse_qsl(page.evaluate("() => location.search").lstrip("?"),
                          keep_blank_values=True))


def _wait_url(page, key, want):
    """Wait until the URL's ``key`` satisfies ``want`` (a value or a predicate); False if never."""
    ok = want if callable(want) else (lambda v: v == want)
    return not wait_settled(lambda: not ok(_url(page).get(key)))


def _read(page):
    return page.evaluate(_READ)


def _tab(page, name):
    page.locator(".bk-tab", has_text=name).first.click()


def _preset_shown(page):
    return _read(page)["selects"].get("Preset")


#: Links whose loops differ in kind: conditionally stable (fast, R0 = 1), stable for every gain
#: (R0 = 5), unstable with comfortable margins (sampled, R0 = 0.2), and a torque limit that
#: cannot hold the load step.
STABILITY_LINKS = ("", "?inertia_ratio=5", "?inertia_ratio=0.2&sample_time=0.01",
                   "?torque_limit=0.5")


def test_stability_tab_shows_the_nyquist_count_and_gain_range(page):
    """The Stability tab's words and the gains rows against python-control's state space,
    after a fresh link, after following links of every kind, and after a key press while the
    tab is open; the plots' crossings sit on |L| = 1 (0 dB) and on −180° (mod 360°)."""
    check = Checker(page)
    _open(page)
    _tab(page, "Stability")
    for query in STABILITY_LINKS:
        _open(page, query)
        _tab(page, "Stability")
        assert wait_until(lambda: set(_read(page)["stability"]) == {"fast", "slow"}, TIMEOUT_S)
        check(f"opening {query or 'the default link'} on the Stability tab")
        points = page.evaluate("""() => { const s = Bokeh.documents[0]
            .get_model_by_name('crossings_fast'); return s ? s.data : null; }""")
        assert points is not None and len(points["kind"]) > 0
        for kind, db, deg in zip(points["kind"], points["db"], points["deg"]):
            if kind == "gain":
                assert abs(db) < 1e-6, points
            else:
                assert abs((deg + 180.0) / 360.0 - round((deg + 180.0) / 360.0)) < 1e-6, points
        text = _read(page)["stability"]
        if "torque_limit=0.5" in query:
            rows = {r[0]: r[1:] for r in _read(page)["tables"]["gains-fast"]}
            assert "cannot out-torque the load" in rows["verdict"][1], rows["verdict"]
        if "sample_time=0.01" in query:
            assert "Closed loop: 2 unstable poles" in text["fast"], text
    _press(page, "Inertia ratio R0", "ArrowLeft", 3)
    check("three key presses on R0 with the Stability tab open")
    assert page.errors == []


def test_every_kind_of_change_shows_the_computed_values(page, tmp_path):
    check = Checker(page)
    _open(page)
    check("opening the page")

    _press(page, "Inertia ratio R0")                    # a slider key press: log10 step 0.01
    if not _wait_url(page, "inertia_ratio", lambda v: abs(float(v) - 10 ** 0.01) < 5e-3):
        check.record("a key press on the R0 slider", [f"URL R0 = {_url(page)['inertia_ratio']}"])
    check("a key press on the R0 slider")

    box = _handle(page, "Load inertia error").bounding_box()   # a drag
    page.mouse.move(box["x"] + box["width"] / 2, box["y"] + box["height"] / 2)
    page.mouse.down()
    page.mouse.move(box["x"] - 40, box["y"] + box["height"] / 2, steps=8)
    page.mouse.up()
    if not _wait_url(page, "err_JL", lambda v: v != "0.2"):
        check.record("a drag", ["URL err_JL did not change"])
    check("dragging the load-inertia-error slider")

    spin = page.locator(".bk-input-group", has=page.locator("label", has_text="Shaft stiffness K_s"))
    spin.locator("input").fill("1.5")                   # typing in a spinner
    spin.locator("input").press("Enter")
    if not _wait_url(page, "K_s", "1.5"):
        check.record("typing K_s", [f"URL: {_url(page)}"])
    check("typing K_s = 1.5")

    for switch in ("off", "on"):                        # the annotations: shown, hidden, shown
        radio = page.locator(".bk-btn-group", has=page.get_by_role("button", name="off",
                                                                   exact=True))
        radio.get_by_role("button", name=switch, exact=True).click()
        if not _wait_url(page, "annotations", switch):
            check.record(f"annotations {switch}", [f"URL: {_url(page)}"])
        check(f"switching the annotations {switch}")

    preset = "Paper R0 = 0.2"                           # a preset: the whole state
    page.locator("select").filter(has_text=preset).first.select_option(preset)
    if not _wait_url(page, "K_s", "1.0"):
        check.record("the preset", [f"URL: {_url(page)}"])
    check(f"the preset {preset!r}")
    url = _url(page)
    want = {k: str(v) for k, v in dict(inertia_ratio=0.2, K_s=1.0, err_JL=0.2).items()}
    check.record("the preset (URL)", [f"{k} = {url[k]}, preset {v}" for k, v in want.items()
                                      if url[k] != v])
    check.record("the preset (selector)", wait_settled(
        lambda: [] if _preset_shown(page) == preset else [f"selector shows {_preset_shown(page)}"]))

    _tab(page, "Frequency responses")                   # a change while a sub-tab is open
    _press(page, "Motor inertia error", "ArrowLeft", 2)
    if not _wait_url(page, "err_JM", "0.08"):
        check.record("the frequency-tab change", [f"URL: {_url(page)}"])
    _tab(page, "Time responses")
    check("a change while the frequency tab was open")
    check.record("leaving the preset", wait_settled(
        lambda: [] if _preset_shown(page) == "custom" else [f"selector shows {_preset_shown(page)}"]))
    page.locator("select").filter(has_text=preset).first.select_option(preset)   # again
    if not _wait_url(page, "err_JM", "0.1"):
        check.record("choosing the same preset again", [f"URL: {_url(page)}"])
    check("choosing the same preset again")

    _tab(page, "Variants")                              # another top-level tab
    check("opening the Variants tab", variants=True)
    _press(page, "Shaft stiffness error", "ArrowRight", 3)
    if not _wait_url(page, "err_Ks", "-0.07"):
        check.record("the Variants-tab change", [f"URL: {_url(page)}"])
    check("a change while the Variants tab was open", variants=True)
    _tab(page, "Compare")
    check("going back to Compare after a change in Variants")

    _tab(page, "Export / import")                       # a JSON import
    params = tmp_path / "lecture.json"
    params.write_text(json.dumps({"inertia_ratio": 3.0, "err_JL": -0.25}))
    page.locator("input[type=file]").first.set_input_files(str(params))
    if not _wait_url(page, "inertia_ratio", "3.0"):
        check.record("the import", [f"URL: {_url(page)}"])
    _tab(page, "Compare")
    check("importing a parameter file")

    before = _url(page)                                 # a file that is not JSON
    bad_file = tmp_path / "notes.json"
    bad_file.write_text("hello, this is not JSON")
    _tab(page, "Export / import")
    page.locator("input[type=file]").first.set_input_files(str(bad_file))
    alert = wait_settled(lambda: [] if any("notes.json" in a for a in _read(page)["alerts"])
                       else ["no notice names notes.json"])
    check.record("importing a non-JSON file", alert)
    notice = " ".join(_read(page)["alerts"])
    check.record("importing a non-JSON file (notice)",
                 [] if "not valid JSON" in notice and "nothing changed" in notice
                 and "link" not in notice else [f"notice: {notice!r}"])
    check.record("importing a non-JSON file (state)",
                 [] if _url(page) == before else [f"URL changed: {_url(page)}"])
    _tab(page, "Compare")
    check("importing a non-JSON file")

    _tab(page, "Robustness map")                        # the map, out of date, a cell click
    page.locator("select").filter(has_text="30").first.select_option("10")
    page.get_by_role("button", name="Compute maps").click()
    page.wait_for_function("""() => { const s = Bokeh.documents[0].get_model_by_name(
        'robustness_fast'); return !!(s && s.data.image && s.data.image.length === 1); }""",
                           timeout=TIMEOUT_S * 1000)
    check.record("computing the maps", [f"status {t!r}" for t in _read(page)["status"]])
    _press(page, "Backlash", "ArrowRight", 2)
    stale = wait_settled(lambda: [] if any("Out of date" in t and "backlash = 0.01" in t
                                         for t in _read(page)["status"])
                       else [f"status: {_read(page)['status']}"])
    check.record("a change the map was not computed for", stale)
    before = _url(page)
    canvas = page.locator(".bk-Figure:visible").first
    box = canvas.bounding_box()
    page.mouse.click(box["x"] + box["width"] * 0.3, box["y"] + box["height"] * 0.6)
    if not _wait_url(page, "inertia_ratio", lambda v: v != before["inertia_ratio"]):
        check.record("the map-cell click", [f"URL: {_url(page)}"])
    check("clicking a robustness-map cell")

    fresh = page.context.new_page()                     # the same link in a fresh tab
    fresh.base = page.base
    _open(fresh, page.evaluate("() => location.search"))
    def gains(p):
        tables = _read(p)["tables"]
        return {k: tables.get(k) for k in ("gains-fast", "gains-slow")}

    same_tables = wait_settled(lambda: [] if gains(fresh) == gains(page) else [
        f"a fresh tab shows {gains(fresh)}, the tab that got there by changes {gains(page)}"])
    check.record("opening the same link in a fresh tab", same_tables)
    fresh.close()
    check.assert_clean()
    assert page.errors == []


#: Viewports the screenshots are taken at: a projector, a desktop, a phone.
VIEWPORTS = {"1366x768": (1366, 768), "1920x1080": (1920, 1080), "390x844": (390, 844)}


@pytest.fixture(scope="session")
def screenshot_dir(tmp_path_factory):
    """Where the screenshots go: $TWOMASS_SCREENSHOTS, else a temporary folder (never the repo)."""
    where = os.environ.get("TWOMASS_SCREENSHOTS")
    if where:
        path = Path(where)
        path.mkdir(parents=True, exist_ok=True)
        return path
    return tmp_path_factory.mktemp("screenshots")


def _painted(page):
    page.evaluate("() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")


@pytest.mark.parametrize("viewport", list(VIEWPORTS))
def test_screenshots_of_every_tab(new_page, screenshot_dir, viewport):
    """A screenshot of every top-level tab and Compare sub-tab, each after its data is shown."""
    w, h = VIEWPORTS[viewport]
    page = new_page({"width": w, "height": h})
    _open(page)
    shots = []

    def shot(name):
        _painted(page)
        path = screenshot_dir / f"{viewport}_{name}.png"
        page.screenshot(path=str(path))
        shots.append(path)

    if w <= NARROW_PX:      # a phone: the controls' drawer opens folded; open it to read them
        page.wait_for_function(f"() => Bokeh.documents[0].get_model_by_name('{DRAWER}')"
                               ".collapsed")
        shot("compare_folded")
        page.get_by_text("Parameters").first.click()
        page.locator(".noUi-handle").first.wait_for(state="visible")
        assert not wait_settled(lambda: screen_mismatches(page))
        shot("drawer_open")
        page.get_by_text("Parameters").first.click()
    else:
        assert not wait_settled(lambda: screen_mismatches(page))

    for k, (sub, (source, column)) in enumerate(SUB_TABS.items()):
        _tab(page, sub)
        page.wait_for_function("""([n, c]) => { const s = Bokeh.documents[0]
            .get_model_by_name(n); return !!(s && s.data[c] && s.data[c].length > 0); }""",
                               arg=[source, column])
        shot(f"compare_{k}_{sub.split()[0].lower()}")
    _tab(page, "Time responses")
    _tab(page, "Robustness map")
    page.locator("select").filter(has_text="30").first.select_option("10")
    page.get_by_role("button", name="Compute maps").click()
    page.wait_for_function("""() => { const s = Bokeh.documents[0].get_model_by_name(
        'robustness_fast'); return !!(s && s.data.image && s.data.image.length === 1); }""")
    shot("robustness")
    _tab(page, "Variants")
    assert not wait_settled(lambda: screen_mismatches(page, variants=True,
                                                      controls=w > NARROW_PX))
    shot("variants")
    _tab(page, "Theory")
    page.locator("math").nth(5).wait_for(state="attached")
    shot("theory")
    _tab(page, "Export / import")
    page.get_by_text("Load parameters").first.wait_for()
    shot("export")
    for path in shots:
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, path
    print(f"\n{len(shots)} screenshots at {viewport} in {screenshot_dir}")
    assert page.errors == []


#: Compare sub-tabs and a source (and column) that holds data once the tab is shown.
SUB_TABS = {"Time responses": ("time_slow", "t"), "Frequency responses": ("freq_slow", "w"),
            "Poles": ("poles_real_slow", "x"), "Coefficient diagram": ("cdm_a_real_slow", "a"),
            "Stability": ("open_loop_slow", "w")}
