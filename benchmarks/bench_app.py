"""Dashboard speed: server-side update cost and browser slider -> all-plots-updated latency.

Run:  python benchmarks/bench_app.py [--changes 25]

Prints medians from one run: the server-side cost of one full update (both observers:
designs, loops, frequency responses, three nonlinear simulations), and in headless Chromium the
slider-change -> all-plots-updated latency of the dashboard next to the same figure for a
trivial one-slider-one-line Panel app (benchmarks/trivial_app.py) served in the same run.
"Updated" means: every named source holds new data and the next frame has been painted.
"""
from __future__ import annotations

import argparse
import contextlib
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
def serve(target, path):
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "panel", "serve", str(target), "--address",
                             "127.0.0.1", "--port", str(port),
                             f"--allow-websocket-origin=127.0.0.1:{port}"], cwd=ROOT,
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
    from twomass_app.dashboard import Dashboard

    d = Dashboard()
    times = []
    for i in range(changes):
        t0 = time.perf_counter()
        d.state.err_JL = round(-0.5 + (i % 20) * 0.05, 3)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def browser_latency(page, url, sources, changes):
    page.goto(url)
    ready = " && ".join(f"Bokeh.documents[0].get_model_by_name('{s}') && "
                        f"Bokeh.documents[0].get_model_by_name('{s}').data" for s in sources)
    page.wait_for_function(f"() => window.Bokeh && Bokeh.documents.length > 0 && {ready}",
                           timeout=60000)
    time.sleep(1.0)
    handle = page.locator(".noUi-handle").nth(1 if len(sources) > 1 else 0)
    handle.focus()
    lat = []
    for i in range(changes + WARMUP):
        page.evaluate("""(names) => { window.__stamp = names.map(n => {
            const m = Bokeh.documents[0].get_model_by_name(n); return m.data; }); }""", sources)
        t0 = time.perf_counter()
        page.keyboard.press("ArrowRight" if i % 2 == 0 else "ArrowLeft")
        page.wait_for_function("""(names) => names.every((n, k) =>
            Bokeh.documents[0].get_model_by_name(n).data !== window.__stamp[k])""",
                               arg=sources, timeout=30000, polling="raf")
        # painted: one more animation frame has been rendered and the main thread is free
        page.evaluate("() => new Promise(r => requestAnimationFrame(() => setTimeout(r, 0)))")
        lat.append(time.perf_counter() - t0)
    return statistics.median(lat[WARMUP:])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--changes", type=int, default=25)
    args = ap.parse_args()
    from playwright.sync_api import sync_playwright

    t_server = server_side(args.changes)
    print(f"server-side full update (both observers + PI baseline): median {t_server * 1e3:.1f} ms")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = browser.new_page(viewport={"width": 1500, "height": 1200})
        with serve(ROOT / "benchmarks" / "trivial_app.py", "trivial_app") as url:
            t_triv = browser_latency(page, url, ["trivial"], args.changes)
        with serve(ROOT / "app", "app") as url:
            t_app = browser_latency(page, url, ["time_fast", "time_slow", "freq_fast",
                                                "freq_slow"], args.changes)
        browser.close()
    print(f"browser slider -> all plots updated, median of {args.changes}: "
          f"trivial app {t_triv * 1e3:.0f} ms, twomass dashboard {t_app * 1e3:.0f} ms, "
          f"ratio {t_app / t_triv:.2f}x (target <= 1.5x)")


if __name__ == "__main__":
    main()
