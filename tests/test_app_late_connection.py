"""A page whose browser connects late still gets its whole page.

The server makes a page's session when the page is fetched and discards it when no websocket
has used it within ``--unused-session-lifetime`` (the deploy's TWOMASS_SESSION_LIFETIME_MS:
15 s); a browser slow to load the page's scripts then connects with the token of a discarded
session, and the server makes the page anew when the websocket connects. The browser pulls the
document while the page is being built in steps (:func:`twomass_app.jobs.in_turns`) and must get
the remaining steps as patches. On the old code it never did: Panel 1.9.4's ``pn.io.hold``
drops the model changes it holds on a page that has not sent ``document_ready`` (it counts on
the page being serialized in full later), and the page stayed half built, without its controls
(seen as "the page was not built in time" in test_app_server_safety.py on heavy links).
"""
from __future__ import annotations

import asyncio
from pathlib import Path

import pytest
from conftest import serve_panel, wait_until
from protocol_client import Session, _find, run_in_thread

pytestmark = pytest.mark.browser     # a served app (no browser)


@pytest.fixture(scope="module")
def server():
    # sessions nobody connects to are discarded after 300 ms (checked every 100 ms); the
    # debug log says when ("Discarding session ...")
    with serve_panel("app/", "app", prefix="twomass_late_",
                     args=("--check-unused-sessions", "100", "--unused-session-lifetime", "300",
                           "--log-level", "debug")) as served:
        yield served


@pytest.mark.parametrize("query", ["", "K_s=79710&t_end=1000"])
def test_a_page_connected_after_its_session_was_discarded_is_built_whole(server, query):
    base, log_path = server

    async def discarded(session_id):
        """Return once the server has discarded the page's session (polling its log)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + 30
        while f"Discarding session {session_id!r}" not in Path(log_path).read_text(
                errors="replace"):
            assert loop.time() < deadline, "the session was not discarded"
            await asyncio.sleep(0.05)    # (polling the log: the wait is on the server)

    async def go():
        s = Session(f"{base}/app?{query}")
        await s.open(timeout=30, before_connect=discarded)   # raises if never built
        sliders = _find(s.doc, lambda m: m.get("name") == "Slider", [])
        await s.change(0.3)                                   # and it computes
        await s.close()
        return len(sliders)

    assert run_in_thread(go()) >= 10
