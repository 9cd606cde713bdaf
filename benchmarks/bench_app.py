"""Dashboard speed where a user waits, as ratios against a trivial Panel app in the same run.

Run:  python benchmarks/bench_app.py [--changes 25] [--loads 5]
      python benchmarks/bench_app.py --baseline-app OTHER_CHECKOUT/app [--rounds 6]

Measured in headless Chromium, against benchmarks/trivial_app.py (one slider, one line) served
in the same run:

1. **slider step**: key press on a slider -> every plot on screen and both gains tables hold new
   data and the next frame is painted (median of ``--changes``), next to the trivial app's key
   press -> its line updated (with Panel's defaults and with ``?debounce=0``, the dashboard's
   setting; target <= 1.25x the trivial app);
2. **page load**: navigation -> every view of the page built and every visible plot painted
   with its data, on a first visit (a new browser context: nothing cached) and on a reload
   (median of ``--loads``; target <= 1.5x the trivial app's);
3. **first opening of each tab**: click -> the tab's figures hold their data (sub-tabs) or its
   content is shown (top-level tabs), painted, on a page left alone for 3 s after it loaded
   (target <= 400 ms). The Variants table, computed when its tab opens, is timed separately.

The server-side cost of one full update (both observers: designs, loops, frequency responses,
three nonlinear simulations) is printed too. "Updated" means: the named sources and the gains
tables hold new data and the next frame has been painted.

With ``--baseline-app`` the app of another checkout (``git worktree add /tmp/base COMMIT``) is
measured in alternating rounds with this one and the trivial app, a fresh page each: single
runs differ by +-15 ms here, so compare medians over rounds.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import socket
import statistics
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WARMUP = 5     # changes not counted (first renders, JIT of the page's code), same for both apps
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def serve(target, path, env=None):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", str(target), "--address",
                             "127.0.0.1", "--port", str(port),
                             f"--allow-websocket-origin=127.0.0.1:{port}"], cwd=ROOT,
                            env={**os.environ, **(env or {})},
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}/{path}"
    try:
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=2)
                break
            except OSError:
                time.sleep(0.2)
        yield url
    finally:
        proc.terminate()
        proc.wait(10)


def server_side(changes):
    from twomass_app.dashboard import Dashboard

    d = Dashboard()
    times = []
    for i in range(changes):
        t0 = time.perf_counter()
        d.state.err_JL = round(-0.5 + (i % 20) * 0.05, 3)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


# What an update changes: a named ColumnDataSource's data, or ("table:<name>") the text of the
# HTML pane that holds <table data-table="<name>"> (the pane draws it as it receives it). A
# closed tab's sources join the document when the tab is first opened.
_FIND = """const find = (n) => {
    if (!n.startsWith('table:')) { const m = Bokeh.documents[0].get_model_by_name(n);
                                   return m ? [m, m.data] : null; }
    const key = 'data-table=&quot;' + n.slice(6) + '&quot;', raw = 'data-table="' + n.slice(6) + '"';
    for (const m of Bokeh.documents[0].all_models) {
      if (typeof m.text === 'string' && (m.text.includes(key) || m.text.includes(raw))) return [m, m.text];
    }
    return null; };"""
_STAMP = "(names) => { " + _FIND + """
    window.__stamp = names.map(n => { const f = find(n); return f ? f[1] : null; }); }"""
_CHANGED = "(names) => { " + _FIND + """
    return names.every((n, k) => { const f = find(n); return f && f[1] !== window.__stamp[k]; }); }"""
_PAINTED = "() => new Promise(r => requestAnimationFrame(() => setTimeout(r, 0)))"


def browser_latency(page, url, sources, changes, tab_sources=None):
    """Median key press -> painted latency; with ``tab_sources`` also the median latency
    of opening the second tab after a change (until those sources are updated and painted)."""
    page.goto(url)
    page.wait_for_function("(names) => { if (!(window.Bokeh && Bokeh.documents.length > 0)) "
                           "return false; " + _FIND + " return names.every(n => find(n)); }",
                           arg=sources, timeout=60000)
    time.sleep(1.0)
    handle = page.locator(".noUi-handle").nth(1 if len(sources) > 1 else 0)
    handle.focus()
    lat, tab = [], []
    for i in range(changes + WARMUP):
        page.evaluate(_STAMP, sources)
        t0 = time.perf_counter()
        page.keyboard.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
        page.wait_for_function(_CHANGED, arg=sources, timeout=30000, polling="raf")
        # painted: one more animation frame has been rendered and the main thread is free
        page.evaluate(_PAINTED)
        lat.append(time.perf_counter() - t0)
        if tab_sources and i % 5 == 4:
            page.evaluate(_STAMP, tab_sources)
            tab_el = page.locator(".bk-tab", has_text="Frequency responses").first.element_handle()
            t0 = time.perf_counter()
            tab_el.evaluate("e => e.click()")
            page.wait_for_function(_CHANGED, arg=tab_sources, timeout=30000, polling="raf")
            page.evaluate(_PAINTED)
            tab.append(time.perf_counter() - t0)
            page.locator(".bk-tab", has_text="Time responses").first.click()
            page.evaluate(_PAINTED)
            time.sleep(0.3)
            handle.focus()
    return statistics.median(lat[WARMUP:]), (statistics.median(tab[1:]) if tab else None)


#: What marks a dashboard update as shown: both time sources and both gains tables. An older
#: checkout (``--baseline-app``) may hold its tables in DataTable sources named gains_<obs>.
APP_SOURCES = ["time_fast", "time_slow", "table:gains-fast", "table:gains-slow"]
OLD_SOURCES = ["time_fast", "time_slow", "gains_fast", "gains_slow"]
#: With the machine shown (``--machine``): its frames too.
MACHINE_SOURCES = ["machine_frames_fast", "machine_frames_slow"]


def _sources(page, url):
    """APP_SOURCES, or OLD_SOURCES for an app whose document has the gains_fast source."""
    page.goto(url)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                           "Bokeh.documents[0].get_model_by_name('time_fast')", timeout=60000)
    old = page.evaluate("() => !!Bokeh.documents[0].get_model_by_name('gains_fast')")
    return OLD_SOURCES if old else APP_SOURCES


#: Every view of the page built (the server's last step of the page is in: no model named
#: page_building; BokehJS's root views have finished their first render).
_FINISHED = """() => { if (!(window.Bokeh && Bokeh.documents.length > 0)) return false;
    if (Bokeh.documents[0].get_model_by_name('page_building')) return false;  // still building
    const views = Object.values(Bokeh.index);
    return views.length > 0 && views.every(v => v.has_finished()); }"""
_HAS_DATA = "(names) => { " + _FIND + """
    return names.every(n => { const f = find(n); if (!f) return false;
      if (n.startsWith('table:')) return true;
      const cols = Object.values(f[1]); return cols.length > 0 && cols[0].length > 0; }); }"""


def _loaded(page, sources, timeout=60000):
    page.wait_for_function(_FINISHED, timeout=timeout, polling="raf")
    page.wait_for_function(_HAS_DATA, arg=sources, timeout=timeout, polling="raf")
    page.evaluate(_PAINTED)


def page_load(browser, url, sources, loads):
    """Median navigation -> loaded and painted: (first visit, reload), in seconds."""
    first, again = [], []
    for _ in range(loads + 1):                      # the first round warms the server
        ctx = browser.new_context(viewport={"width": 1500, "height": 1200})
        page = ctx.new_page()
        t0 = time.perf_counter()
        page.goto(url)
        _loaded(page, sources)
        first.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        page.reload()
        _loaded(page, sources)
        again.append(time.perf_counter() - t0)
        ctx.close()
    return statistics.median(first[1:]), statistics.median(again[1:])


#: How long a page is left alone before a tab is opened (ms).
IDLE_BEFORE_TAB_MS = 3000
#: tab -> what shows that it is open: named sources with data (sub-tabs), or a text shown
TABS = {"Frequency responses": ["freq_fast", "freq_slow"],
        "Poles": ["poles_nominal_fast", "poles_nominal_slow"],
        "Coefficient diagram": ["cdm_a_nominal_fast", "cdm_a_nominal_slow"],
        "Robustness map": "Compute maps", "Variants": "Each row changes one thing",
        "Theory": "Comparison of Torsional Vibration Controls",   # (the paper's title)
        "Export / import": "Load parameters"}


def _first_opening(browser, url, tab, shown, sources=None) -> float:
    """Click -> shown and painted (s) of ``tab`` on a fresh page left alone for
    :data:`IDLE_BEFORE_TAB_MS` after its build (and ``sources``' data) were done. ``shown``:
    named sources with data, a text shown, or a callable waiting on the page itself."""
    page = browser.new_page(viewport={"width": 1500, "height": 1200})
    page.goto(url)
    if sources:
        _loaded(page, sources)
    else:
        page.wait_for_function(_FINISHED, timeout=60000, polling="raf")
    # a user who opens a tab a few seconds after the page loaded
    page.wait_for_timeout(IDLE_BEFORE_TAB_MS)
    page.evaluate(_PAINTED)
    el = page.locator(".bk-tab", has_text=tab).first.element_handle()
    t0 = time.perf_counter()
    el.evaluate("e => e.click()")
    if callable(shown):
        shown(page)
    elif isinstance(shown, list):
        page.wait_for_function(_HAS_DATA, arg=shown, timeout=60000, polling="raf")
    else:
        page.get_by_text(shown).first.wait_for(state="visible", timeout=60000)
    page.wait_for_function(_FINISHED, timeout=60000, polling="raf")
    page.evaluate(_PAINTED)
    elapsed = time.perf_counter() - t0
    page.close()
    return elapsed


def _variants_table(page):
    page.wait_for_function("() => { " + _FIND + " const f = find('table:variants');"
                           " return !!f; }", timeout=60000, polling="raf")


def tab_openings(browser, url):
    """Per tab: click -> shown and painted (s), on a fresh page whose background build is done;
    and the Variants table's click -> filled."""
    out = {name: _first_opening(browser, url, name, shown, APP_SOURCES)
           for name, shown in TABS.items()}
    out["Variants table"] = _first_opening(browser, url, "Variants", _variants_table,
                                           APP_SOURCES)
    return out


def tab_floor(browser, openings=6):
    """Median first opening (s) of a tab of 1, 3 and 6 bare figures (``tab_floor_app.py``; the
    dashboard's Frequency tab has six), each on a fresh page whose build is done."""
    with serve(ROOT / "benchmarks" / "tab_floor_app.py", "tab_floor_app") as url:
        return {query: statistics.median([
            _first_opening(browser, url + query, "Frequency", ["freq_fast"])
            for _ in range(openings)][1:])
            for query in ("?n=1", "?n=3", "?n=6", "?n=6&mode=grid")}


def compare(app: Path, baseline: Path, rounds: int, changes: int) -> None:
    """Alternate rounds of the trivial app, ``baseline`` and ``app`` (a fresh page each)."""
    from playwright.sync_api import sync_playwright

    res = {"trivial": [], "baseline": [], "app": []}
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        for r in range(rounds):
            for name, target, path in (("trivial", ROOT / "benchmarks" / "trivial_app.py",
                                        "trivial_app"), ("baseline", baseline, "app"),
                                       ("app", app, "app")):
                page = browser.new_page(viewport={"width": 1500, "height": 1200})
                # the baseline's own packages (not this checkout's editable install)
                env = ({"PYTHONPATH": os.pathsep.join([str(baseline), str(baseline.parent)])}
                       if name == "baseline" else None)
                with serve(target, path, env) as url:
                    if name == "trivial":
                        t, _ = browser_latency(page, url + "?debounce=0", ["trivial"], changes)
                    else:
                        t, _ = browser_latency(page, url, _sources(page, url), changes,
                                               tab_sources=["freq_fast", "freq_slow"])
                res[name].append(t)
                page.close()
            print(f"round {r + 1}: " + ", ".join(f"{k} {v[-1] * 1e3:.0f} ms"
                                                  for k, v in res.items()), flush=True)
        browser.close()
    med = {k: statistics.median(v) for k, v in res.items()}
    print(f"medians of {rounds} rounds x {changes} key presses: trivial {med['trivial'] * 1e3:.0f} "
          f"ms, baseline {med['baseline'] * 1e3:.0f} ms ({med['baseline'] / med['trivial']:.2f}x), "
          f"this app {med['app'] * 1e3:.0f} ms ({med['app'] / med['trivial']:.2f}x); "
          f"app / baseline {med['app'] / med['baseline']:.2f}x")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--changes", type=int, default=25)
    ap.add_argument("--loads", type=int, default=5, help="page loads per app (first visit + reload)")
    ap.add_argument("--baseline-app", type=Path, default=None,
                    help="the app/ folder of another checkout (e.g. a git worktree of an older "
                         "commit): alternate rounds of it and this app")
    ap.add_argument("--rounds", type=int, default=6, help="rounds with --baseline-app")
    ap.add_argument("--machine", action="store_true",
                    help="also time the key press with the animated machine shown (?machine=on: "
                         "its frames are sent with every result)")
    ap.add_argument("--tab-floor", action="store_true",
                    help="also open a tab of 1, 3 and 6 bare figures (tab_floor_app.py): what a "
                         "first opening costs in BokehJS here, whatever the app does")
    args = ap.parse_args()
    if args.baseline_app is not None:
        compare(ROOT / "app", args.baseline_app, args.rounds, args.changes)
        return
    from playwright.sync_api import sync_playwright

    t_server = server_side(args.changes)
    print(f"server-side full update (both observers + PI baseline): median {t_server * 1e3:.1f} ms")
    trivial = ROOT / "benchmarks" / "trivial_app.py"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1200})
        with serve(trivial, "trivial_app") as url:
            t_triv, _ = browser_latency(page, url, ["trivial"], args.changes)
            t_triv0, _ = browser_latency(page, url + "?debounce=0", ["trivial"], args.changes)
            load_triv = page_load(browser, url, ["trivial"], args.loads)
        with serve(ROOT / "app", "app") as url:
            t_app, t_tab = browser_latency(page, url, APP_SOURCES, args.changes,
                                           tab_sources=["freq_fast", "freq_slow"])
            load_app = page_load(browser, url, APP_SOURCES, args.loads)
            tabs = tab_openings(browser, url)
            t_machine = (browser_latency(page, url + "?machine=on", APP_SOURCES + MACHINE_SOURCES,
                                         args.changes)[0] if args.machine else None)
        floor = tab_floor(browser) if args.tab_floor else {}
        browser.close()
    ms = lambda t: f"{t * 1e3:5.0f} ms"  # noqa: E731
    print(f"1. key press -> all plots on screen updated and painted, median of {args.changes}:\n"
          f"  trivial app (Panel's defaults)      {ms(t_triv)}\n"
          f"  trivial app, no server debounce     {ms(t_triv0)}\n"
          f"  twomass dashboard                   {ms(t_app)}   ratio {t_app / t_triv:.2f}x "
          f"(target <= 1.25x; {t_app / t_triv0:.2f}x the no-debounce trivial app)\n"
          f"  then opening the frequency tab      {ms(t_tab)} (its data is sent on opening)"
          + (f"\n  dashboard with the machine shown    {ms(t_machine)}   ratio "
             f"{t_machine / t_triv:.2f}x" if t_machine is not None else ""))
    print(f"2. page load -> every plot painted with its data, median of {args.loads}:\n"
          f"  first visit: trivial {ms(load_triv[0])}, dashboard {ms(load_app[0])}   ratio "
          f"{load_app[0] / load_triv[0]:.2f}x (target <= 1.5x)\n"
          f"  reload:      trivial {ms(load_triv[1])}, dashboard {ms(load_app[1])}   ratio "
          f"{load_app[1] / load_triv[1]:.2f}x (target <= 1.5x)")
    print("3. first opening of each tab -> shown and painted (target <= 400 ms):")
    for name, t in tabs.items():
        note = "  (computed on opening; not a tab-opening figure)" if name == "Variants table" else ""
        print(f"  {name:<22} {ms(t)}{note}")
    if floor:
        print("4. floor: first opening of a tab of bare figures (tab_floor_app.py), median:")
        for query, t in floor.items():
            print(f"  {query:<22} {ms(t)}   Frequency responses / this: "
                  f"{tabs['Frequency responses'] / t:.2f}x")


if __name__ == "__main__":
    main()
