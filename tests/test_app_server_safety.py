"""A class cannot break the server: heavy work off the event loop, maps queued, odd links.

Each test talks to a real ``panel serve app/`` over the Bokeh websocket protocol
(``benchmarks/protocol_client.py``), as several browser tabs would, and waits by polling the
messages the server sends (no fixed sleeps decide an outcome).
"""
from __future__ import annotations

import asyncio
import html
import json
import re
import urllib.request
from pathlib import Path

import pytest
from conftest import serve_panel, wait_until
from protocol_client import _find
from test_app_protocol import Client, _run

pytestmark = pytest.mark.browser

#: The heaviest Compare state the page takes (t_end is cut to the step budget): each of the 24
#: Variants runs is then ~MAX_RUN_STEPS steps, seconds of work on two cores.
HEAVY = "K_s=79710&t_end=1000"


@pytest.fixture(scope="module")
def server():
    # sessions of closed pages are destroyed within ~1 s (default: 15 s unused, checked every 17 s)
    with serve_panel("app/", "app", prefix="twomass_safety_",
                     args=("--check-unused-sessions", "500",
                           "--unused-session-lifetime", "500")) as served:
        yield served


class Page(Client):
    """A protocol session that keeps every message and can wait for one."""

    async def open(self, timeout: float = 60.0) -> None:
        await super().open(timeout)
        self.seen: list[tuple[str, str]] = []

    async def wait_for(self, pred, timeout=60.0):
        """Read messages until ``pred(msgtype, content)``; returns that content."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            msgtype, content = await self._next(deadline - loop.time())
            self.seen.append((msgtype, content))
            if pred(msgtype, content):
                return content

    async def event(self, model, name):
        await self._send("PATCH-DOC", {"events": [{
            "kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": {
                "type": "event", "name": name, "values": {
                    "type": "map", "entries": [["model", {"id": model["id"]}]]}}}]})

    async def set(self, model, attr, value):
        await self._send("PATCH-DOC", {"events": [{
            "kind": "ModelChanged", "model": {"id": model["id"]}, "attr": attr, "new": value}]})

    def main_tabs(self):
        return _find(self.doc, lambda m: str(m.get("name")).endswith("Tabs") and any(
            str(t.get("attributes", {}).get("title")) == "Robustness map"
            for t in _find(m, lambda x: x.get("name") == "TabPanel", [])), [])[0]

    async def open_tab(self, index, marker):
        """Open a main tab; returns the models the server sent for it (found by ``marker``)."""
        await self.set(self.main_tabs(), "active", index)
        content = await self.wait_for(lambda t, c: t == "PATCH-DOC" and marker in c)
        return json.loads(content)

    def notices(self) -> str:
        """Every notice text the server sent so far (unescaped)."""
        out = []
        for msgtype, content in self.seen:
            if msgtype == "PATCH-DOC" and "tm-notice" in content:
                for ev in json.loads(content).get("events", []):
                    new = ev.get("new")
                    if isinstance(new, str) and "tm-notice" in new:
                        out += [html.unescape(p) for p in
                                re.findall(r"<p>(.*?)</p>", html.unescape(new))]
        return " | ".join(out)


def _log_since(log_path, start):
    with open(log_path, errors="replace") as f:
        f.seek(start)
        return f.read()


def _notice_in_doc(doc) -> str:
    texts = [m["attributes"]["text"] for m in _find(
        doc, lambda m: "tm-notice" in str(m.get("attributes", {}).get("text", "")), [])]
    return html.unescape(" ".join(texts))


def test_heavy_work_of_one_page_does_not_hold_up_another(server):
    """While page A computes its Variants twice over (24 runs of ~MAX_RUN_STEPS steps, then
    again for the load inertia it was moved to meanwhile: ~7 s here), page B opens and gets its
    whole document first: A's work runs off the event loop. On the old code B's page waited for
    A's batch (issue 12: new visitors waited 12-14 s).

    Twice over, not once: one batch takes ~3.5 s here, and B's page, built in steps over the
    websocket, ~2-4 s, so after a single batch the order was a coin toss. A shows no Variants
    table between the two (the first result is of a state it has left)."""
    base, log_path = server
    order = []

    async def go():
        a = Page(f"{base}/app?{HEAVY}")
        await a.open()
        await a.set(a.main_tabs(), "active", 2)          # Variants: the batch starts
        await a.set({"id": a.slider_id}, "value", 0.3)   # ... and the next one waits for it
        b = Page(f"{base}/app")
        b_open = asyncio.ensure_future(b.open())
        a_done = asyncio.ensure_future(a.wait_for(
            lambda t, c: t == "PATCH-DOC" and "data-table=&quot;variants&quot;" in c,
            timeout=120))
        done, _ = await asyncio.wait([b_open, a_done], return_when=asyncio.FIRST_COMPLETED)
        order.append("B page" if b_open in done else "A variants")
        await asyncio.gather(b_open, a_done)
        order.append("both")
        await a.close()
        await b.close()
    _run(go())
    assert order == ["B page", "both"], order


def test_a_heavy_link_is_shortened_with_a_notice_and_the_page_keeps_working(server):
    base, _ = server

    async def go():
        a = Page(f"{base}/app?{HEAVY}")
        await a.open()
        text = _notice_in_doc(a.doc)
        latency = await a.change(0.3)            # the load-inertia slider: new data arrives
        await a.close()
        return text, latency
    text, latency = _run(go())
    assert "t_end" in text and "integration steps" in text, text
    assert latency > 0


@pytest.mark.parametrize("query,expect", [
    ("x=" + "1" * 5000, "unknown key"),                  # Panel's own parsing raised here
    ("K_s=" + "1" * 5000, "5000 characters"),
    ("view=" + "7" * 4400, "4400 characters"),
    ("&".join(f"k{i}=1" for i in range(1200)), "and 1195 more"),   # Tornado: a bare 400
], ids=["5000-digit unknown key", "5000-digit K_s", "4400-digit view", "1200 keys"])
def test_an_odd_link_gets_a_notice_and_a_working_page(server, query, expect):
    base, log_path = server
    start = Path(log_path).stat().st_size
    with urllib.request.urlopen(f"{base}/app?{query}", timeout=30) as r:
        assert r.status == 200

    async def go():
        a = Page(f"{base}/app?{query}")
        await a.open()
        text = _notice_in_doc(a.doc)
        await a.change(0.3)                  # the session is alive: the change is computed
        await a.close()
        return text
    text = _run(go())
    assert expect in text, text[:500]
    assert len(text) < 1000
    log = _log_since(log_path, start)
    assert "Traceback" not in log and "Error running application handler" not in log, log[-2000:]


def test_markdown_in_a_link_is_shown_as_text(server):
    """?view=[Re-login here](https://evil.example) was a clickable link inside the warning."""
    base, _ = server
    query = "view=[Re-login here](https://evil.example)&backlash=![x](http://127.0.0.1:9/px.png)"

    async def go():
        a = Page(f"{base}/app?{urllib.parse.quote(query, safe='=&')}")
        await a.open()
        models = _find(a.doc, lambda m: "tm-notice" in str(m.get("attributes", {}).get("text", "")), [])
        await a.close()
        return models
    import urllib.parse
    models = _run(go())
    assert len(models) == 1
    m = models[0]
    raw = html.unescape(m["attributes"]["text"])
    assert "<a" not in raw and "<img" not in raw and "evil.example" in raw
    # the pane is plain HTML (no Markdown renderer in the page's model)
    assert m["name"].endswith("HTML") and "Markdown" not in m["name"]


def _map_models(doc):
    button = _find(doc, lambda m: str(m.get("name")).endswith("Button") and
                   m.get("attributes", {}).get("label") == "Compute maps", [])[0]
    cells = _find(doc, lambda m: str(m.get("name")).endswith("Select") and
                  m.get("attributes", {}).get("title") == "Cells per axis", [])[0]
    return button, cells


def test_ten_clicks_compute_one_map_and_the_rest_are_refused(server):
    """The page disables the button while its map computes; a client need not: on the old code
    10 click events ran ~8 maps."""
    base, log_path = server
    start = Path(log_path).stat().st_size

    async def go():
        a = Page(f"{base}/app?t_end=200")
        await a.open()
        button, cells = _map_models(await a.open_tab(1, "Compute maps"))
        await a.set(cells, "value", "20")
        for _ in range(10):                  # the button is disabled in the page: not here
            await a.event(button, "button_click")
        await a.wait_for(lambda t, c: "cells per observer" in c, timeout=120)
        await asyncio.sleep(0)
        await a.close()
        return a.notices(), [c for t, c in a.seen]
    notices, contents = _run(go())
    assert "Compute maps: a map for this page is already being computed" in notices, notices
    # one refusal per extra click (the page shows the same notice; the log counts them)
    log = _log_since(log_path, start)
    assert log.count("notice: Compute maps: a map for this page is already") == 9, log[-2000:]
    drawn = sum(c.count("cells per observer") for c in contents)
    assert drawn == 1, drawn


def test_maps_wait_their_turn_and_a_closed_page_leaves_the_queue(server):
    base, log_path = server
    start = Path(log_path).stat().st_size

    async def go():
        pages = [Page(f"{base}/app?t_end=400") for _ in range(3)]
        for p in pages:
            await p.open()
        models = [_map_models(await p.open_tab(1, "Compute maps")) for p in pages]
        for p, (button, cells) in zip(pages, models):
            await p.set(cells, "value", "50")
            await p.event(button, "button_click")
        # the second and third are told their place
        await pages[1].wait_for(lambda t, c: "1 map before this one" in c)
        await pages[2].wait_for(lambda t, c: "2 maps before this one" in c)
        await pages[2].close()               # leaves the queue once its session is destroyed
        await pages[1].wait_for(lambda t, c: "cells per observer" in c, timeout=240)
        await pages[0].close()
        await pages[1].close()
    _run(go())
    wait_until(lambda: "map left the queue" in _log_since(log_path, start), 30, interval=0.2)
    log = _log_since(log_path, start)
    assert "map left the queue" in log, log[-2000:]
    assert "Traceback" not in log, log[-3000:]
