"""The server logs numba's threading layer once per process (twomass_app.startup, issue 12).

``workqueue`` (a plain pip install without libgomp or TBB) is not thread-safe: the log must say
which layer runs, and warn when batches are therefore serialized.
"""
from __future__ import annotations

import importlib
import logging
import os
import re
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numba
import pytest

import twomass as tm

APP = Path(__file__).resolve().parents[1] / "app"


@pytest.fixture()
def startup(monkeypatch):
    mod = importlib.import_module("twomass_app.startup")
    monkeypatch.setattr(mod, "_layer", None)     # as in a fresh process
    return mod


def _layer_lines(caplog):
    return [r for r in caplog.records
            if r.name == "twomass.app" and r.getMessage().startswith("numba threading layer")]


def test_logs_the_layer_in_use_once(startup, caplog, monkeypatch):
    calls = []
    real = tm.simulate_batch
    monkeypatch.setattr(tm, "simulate_batch", lambda s: calls.append(1) or real(s))
    caplog.set_level(logging.INFO, logger="twomass.app")
    layer = startup.log_threading_layer()
    assert layer == numba.threading_layer() and layer in ("tbb", "omp", "workqueue")
    lines = _layer_lines(caplog)
    assert [r.getMessage() for r in lines if r.levelno == logging.INFO] == \
        [f"numba threading layer: {layer}"]
    assert len(calls) == 1                        # one tiny parallel call
    for _ in range(3):                            # later sessions: nothing logged, nothing run
        assert startup.log_threading_layer() == layer
    assert len(_layer_lines(caplog)) == len(lines) and len(calls) == 1


def test_concurrent_first_calls_log_once(startup, caplog):
    caplog.set_level(logging.INFO, logger="twomass.app")
    seen = []
    threads = [threading.Thread(target=lambda: seen.append(startup.log_threading_layer()))
               for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(set(seen)) == 1 and len(seen) == 4
    assert len([r for r in _layer_lines(caplog) if r.levelno == logging.INFO]) == 1


def test_a_failing_parallel_call_is_a_warning_not_an_error(startup, caplog, monkeypatch):
    def broken(s):
        raise ValueError("No threading layer could be loaded.")
    monkeypatch.setattr(tm, "simulate_batch", broken)
    caplog.set_level(logging.INFO, logger="twomass.app")
    assert startup.log_threading_layer() == "unknown"
    (rec,) = _layer_lines(caplog)
    assert rec.levelno == logging.WARNING and "No threading layer" in rec.getMessage()


def test_workqueue_is_logged_with_a_warning_in_a_real_process():
    script = textwrap.dedent("""
        import logging
        logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s %(message)s")
        from twomass_app.startup import log_threading_layer
        print(log_threading_layer(), log_threading_layer())
    """)
    env = {**os.environ, "NUMBA_THREADING_LAYER": "workqueue"}
    r = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split() == ["workqueue", "workqueue"]
    lines = [ln for ln in r.stderr.splitlines() if "numba threading layer" in ln]
    assert lines[0] == "INFO twomass.app numba threading layer: workqueue", lines
    assert len(lines) == 2 and lines[1].startswith("WARNING twomass.app numba threading layer "
                                                   "workqueue is not thread-safe")
    assert "serialized" in lines[1]


def test_the_app_logs_it_at_start():
    main = (APP / "main.py").read_text()
    assert re.search(r"^from twomass_app\.startup import .*\blog_threading_layer\b", main, re.M)
    assert "\nlog_threading_layer()" in main


def test_the_app_serializes_without_computing_dropped_defaults():
    # the shim is tested in test_app_compat; here: the served app puts it in, once per process
    main = (APP / "main.py").read_text()
    assert re.search(r"^from twomass_app\.compat import \([^)]*\bserialize_without_defaults\b",
                     main, re.M)
    assert "\nserialize_without_defaults()" in main


def test_a_write_to_a_closed_page_is_one_log_line_and_other_errors_go_on(caplog):
    # the loop's handler for unretrieved task exceptions: a websocket its browser closed is
    # one INFO line (no traceback); any other exception reaches the previous handler
    import asyncio
    import logging

    from tornado.websocket import WebSocketClosedError

    from twomass_app.startup import quiet_closed_websockets

    loop = asyncio.new_event_loop()
    seen = []
    loop.set_exception_handler(lambda lp, ctx: seen.append(ctx["exception"]))
    try:
        quiet_closed_websockets(loop)
        with caplog.at_level(logging.INFO, logger="twomass.app"):
            loop.call_exception_handler({"message": "Task exception was never retrieved",
                                         "exception": WebSocketClosedError()})
        assert seen == [] and "a page closed while an update was sent" in caplog.text
        other = ValueError("a real fault")
        loop.call_exception_handler({"message": "boom", "exception": other})
        assert seen == [other]
    finally:
        loop.close()


def test_the_app_quiets_closed_websockets():
    from conftest import REPO_ROOT

    assert "quiet_closed_websockets(IOLoop.current().asyncio_loop)" in (
        REPO_ROOT / "app" / "main.py").read_text()
