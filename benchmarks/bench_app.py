"""Dashboard speed: server-side update cost and browser slider -> all-plots-updated latency.

Run:  python benchmarks/bench_app.py [--changes 25]
      python benchmarks/bench_app.py --baseline-app OTHER_CHECKOUT/app [--rounds 6]

Prints medians from one run: the server-side cost of one full update (both observers:
designs, loops, frequency responses, three nonlinear simulations), and in headless Chromium the
slider-change -> all-plots-updated latency of the dashboard next to the same figure for a
trivial one-slider-one-line Panel app (benchmarks/trivial_app.py) served in the same run.
"Updated" means: every source of the plots on screen and both gains tables hold new data, and
the next frame has been painted. The dashboard sends a closed tab's data when the tab is opened, so the
tab-switch latency after a change is measured too. Panel waits 50 ms (``_debounce``) before it
handles a change of a widget; the dashboard sets that to 0 (SERVER_DEBOUNCE_MS), so the trivial
app is measured both with Panel's defaults and with the same setting (``?debounce=0``).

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
    sys.path.insert(0, str(ROOT / "app"))
    from twomass_app.dashboard import Dashboard  # noqa: E402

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


def _sources(page, url):
    """APP_SOURCES, or OLD_SOURCES for an app whose document has the gains_fast source."""
    page.goto(url)
    page.wait_for_function("() => window.Bokeh && Bokeh.documents.length > 0 && "
                           "Bokeh.documents[0].get_model_by_name('time_fast')", timeout=60000)
    old = page.evaluate("() => !!Bokeh.documents[0].get_model_by_name('gains_fast')")
    return OLD_SOURCES if old else APP_SOURCES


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
                with serve(target, path) as url:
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
    ap.add_argument("--baseline-app", type=Path, default=None,
                    help="the app/ folder of another checkout (e.g. a git worktree of an older "
                         "commit): alternate rounds of it and this app")
    ap.add_argument("--rounds", type=int, default=6, help="rounds with --baseline-app")
    args = ap.parse_args()
    if args.baseline_app is not None:
        compare(ROOT / "app", args.baseline_app, args.rounds, args.changes)
        return
    from playwright.sync_api import sync_playwright

    t_server = server_side(args.changes)
    print(f"server-side full update (both observers + PI baseline): median {t_server * 1e3:.1f} ms")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1200})
        trivial = ROOT / "benchmarks" / "trivial_app.py"
        with serve(trivial, "trivial_app") as url:
            t_triv, _ = browser_latency(page, url, ["trivial"], args.changes)
            t_triv0, _ = browser_latency(page, url + "?debounce=0", ["trivial"], args.changes)
        with serve(ROOT / "app", "app") as url:
            t_app, t_tab = browser_latency(page, url, APP_SOURCES, args.changes,
                                           tab_sources=["freq_fast", "freq_slow"])
        browser.close()
    print(f"browser key press -> all plots on screen updated and painted, median of "
          f"{args.changes}:\n"
          f"  trivial app (Panel's defaults)      {t_triv * 1e3:5.0f} ms\n"
          f"  twomass dashboard                   {t_app * 1e3:5.0f} ms   ratio "
          f"{t_app / t_triv:.2f}x (target <= 1.5x)\n"
          f"  trivial app, no server debounce     {t_triv0 * 1e3:5.0f} ms   (like for like: the "
          f"dashboard handles changes at once; ratio {t_app / t_triv0:.2f}x)\n"
          f"  then opening the frequency tab      {t_tab * 1e3:5.0f} ms (its data is sent on opening)")


if __name__ == "__main__":
    main()
