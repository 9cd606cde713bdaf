"""Shared fixtures and helpers: a live ``panel serve``, headless Chromium, polling waits.

``twomass_app`` is an installed package (``pip install -e .``); benchmarks/ (the protocol
client, the reference model) is on ``sys.path`` through pytest's ``pythonpath`` (pyproject).

Browser tests use plain ``playwright.sync_api`` with the Debian chromium at
/usr/bin/chromium (pytest-playwright's own browser lookup is not used: the
``browser`` fixture below overrides it).
"""
from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest

TESTS_DIR = Path(__file__).resolve().parent
REPO_ROOT = TESTS_DIR.parent
APP_DIR = REPO_ROOT / "app"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SERVER_TIMEOUT = 60.0
#: How long a browser test waits for the page to show something (s).
TIMEOUT_S = float(os.environ.get("TWOMASS_SCREEN_TIMEOUT", "60"))


def wait_until(predicate, timeout: float, interval: float = 0.05):
    """Call ``predicate()`` until it returns a truthy value or ``timeout`` seconds have passed;
    returns its last value (falsy on a timeout: the caller's assertion says what was missing)."""
    deadline = time.monotonic() + timeout
    while True:
        result = predicate()
        if result or time.monotonic() >= deadline:
            return result
        time.sleep(interval)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc: subprocess.Popen) -> None:
    """Terminate the server and every process of its session (own process group)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        return
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=10)


@contextlib.contextmanager
def serve_panel(target: str, path: str, prefix: str = "twomass_app_", args=()):
    """``panel serve <target> [args]`` on a free loopback port until /<path> answers 200.

    Yields (base_url, log_path); stops the server (process group) afterwards.
    """
    port = _free_port()
    base = f"http://127.0.0.1:{port}"
    log_path = Path(tempfile.mkdtemp(prefix=prefix)) / "panel_serve.log"
    cmd = [sys.executable, "-m", "panel", "serve", str(target), "--address", "127.0.0.1",
           "--port", str(port), f"--allow-websocket-origin=127.0.0.1:{port}", *args]
    with open(log_path, "wb") as log:
        proc = subprocess.Popen(cmd, cwd=REPO_ROOT, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
    def answered():
        if proc.poll() is not None:
            pytest.fail(f"panel serve exited with {proc.returncode}:\n{log_path.read_text()}")
        try:
            with urllib.request.urlopen(f"{base}/{path}", timeout=10) as r:
                return r.status == 200
        except (urllib.error.URLError, ConnectionError, OSError):
            return False

    try:
        if not wait_until(answered, SERVER_TIMEOUT, interval=0.3):
            pytest.fail(f"panel serve did not answer within {SERVER_TIMEOUT:g} s:\n"
                        f"{log_path.read_text()}")
        yield base, log_path
    finally:
        _stop(proc)


class AtOnce:
    """An executor that runs the work inside ``submit``: a job done before ``submit`` returns
    (without a session a job's result arrives on its worker thread, which may beat the
    caller's next line)."""

    def submit(self, fn, *args):
        fn(*args)


#: Fixtures that open a served app or a browser: a test using one is a browser test.
BROWSER_FIXTURES = {"app_server", "browser", "page"}


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Mark every test that uses a :data:`BROWSER_FIXTURES` fixture ``browser`` (before ``-m``
    selects): the quick loop (``-m "not browser ..."``) never starts a server or a browser,
    whether or not a test file remembered the mark."""
    for item in items:
        if BROWSER_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.browser)
    # the Docker check first (~4-11 min in one test): with the README's ``-n 3 --dist loadfile
    # --no-loadscope-reorder`` the other workers run every other file meanwhile, and no worker
    # is left with it at the end
    items.sort(key=lambda item: item.get_closest_marker("docker") is None)


@pytest.fixture(scope="session")
def app_server():
    """``panel serve app/`` on a free loopback port; yields (base_url, log_path)."""
    with serve_panel("app/", "app") as served:
        yield served


@pytest.fixture(scope="session")
def browser():
    """Headless Debian chromium through playwright.sync_api (no ``playwright install``)."""
    if not CHROMIUM.exists():
        pytest.skip(f"{CHROMIUM} not found: install Debian's chromium (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with sync_api.sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture
def new_page(app_server, browser):
    """``new_page(viewport, **context options)``: a page of a fresh browser context on the
    served app (``page.base`` its address, ``page.errors`` its uncaught errors); every context
    closes after the test."""
    contexts = []

    def make(viewport, **kw):
        ctx = browser.new_context(viewport=viewport, **kw)
        ctx.set_default_timeout(TIMEOUT_S * 1000)
        contexts.append(ctx)
        p = ctx.new_page()
        p.base = app_server[0]
        p.errors = []
        p.on("pageerror", lambda e: p.errors.append(str(e)))
        return p
    try:
        yield make
    finally:
        for ctx in contexts:
            ctx.close()


@pytest.fixture
def page(new_page):
    """A page on a 1366 x 768 screen (a projector)."""
    return new_page({"width": 1366, "height": 768})
