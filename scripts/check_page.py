"""Open the dashboard in headless Chromium and check it works: python scripts/check_page.py URL.

Exit 0 when the page loads the data of both observers, shows no console error and makes no
request outside the server's host; prints what it found.
"""
import sys
import time
from urllib.parse import urlparse

from playwright.sync_api import sync_playwright

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def main(url: str) -> int:
    host = urlparse(url).netloc
    errors, foreign = [], set()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
        page = browser.new_page()
        page.on("console", lambda m: m.type == "error" and errors.append(m.text))
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: urlparse(r.url).netloc not in (host, "") and
                foreign.add(urlparse(r.url).netloc))
        t0 = time.perf_counter()
        page.goto(url, timeout=60000)
        page.wait_for_function("""() => window.Bokeh && Bokeh.documents.length > 0 &&
            ['time_fast', 'time_slow'].every(n => { const m = Bokeh.documents[0].get_model_by_name(n);
                                                    return m && m.data.t && m.data.t.length > 0; })""",
                               timeout=60000)
        n = page.evaluate("() => Bokeh.documents[0].get_model_by_name('time_fast').data.t.length")
        browser.close()
    print(f"page {url}: data of both observers in {time.perf_counter() - t0:.1f} s ({n} samples); "
          f"console errors: {errors or 'none'}; foreign hosts: {sorted(foreign) or 'none'}")
    return 0 if not errors and not foreign and n > 0 else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
