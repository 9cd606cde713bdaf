"""A light client of the Bokeh server protocol, for load tests: many sessions on one event loop.

Each :class:`Session` does what a browser tab does on the wire, and nothing more:

1. ``GET /app`` (the page: the server creates the session; a proxy may set a route cookie),
2. opens the websocket with the page's session token (and the cookie),
3. ``PULL-DOC-REQ`` -> ``PULL-DOC-REPLY`` (the document, kept as JSON only),
4. sends the ``document_ready`` event, as BokehJS does once it has drawn the pulled page
   (Panel then runs its onload callbacks), and reads the ``PATCH-DOC`` messages that complete
   the page if it was pulled while still being built,
5. changes a slider's ``value`` (``PATCH-DOC``) and waits for the server's ``PATCH-DOC``
   that carries new data for a named ColumnDataSource.

No Bokeh document is rebuilt on the client (``bokeh.client`` does, and at 30 sessions its own
CPU use on these 2-core machines would be most of what is measured). Wire format: each message
is three text frames (header, metadata, content JSON), then ``num_buffers`` pairs of a text
buffer header and a binary payload.
"""
from __future__ import annotations

import asyncio
import itertools
import json
import re
import time
import urllib.parse

from bokeh.util.token import get_session_id
from tornado.httpclient import AsyncHTTPClient, HTTPRequest
from tornado.websocket import websocket_connect

_TOKEN = re.compile(r'"token":\s*"([^"]+)"')
#: The names of the app's page mark while the page is built and once it is complete
#: (twomass_app.dashboard.BUILDING, BUILT)
BUILDING, BUILT = '"page_building"', '"page_built"'
_ids = itertools.count(1)


class ProtocolError(RuntimeError):
    """The server answered with something a browser would not accept."""


def _find(node, pred, out):
    """Models (dicts with type "object") anywhere in a serialized document that match ``pred``."""
    if isinstance(node, dict):
        if node.get("type") == "object" and pred(node):
            out.append(node)
        for v in node.values():
            _find(v, pred, out)
    elif isinstance(node, list):
        for v in node:
            _find(v, pred, out)
    return out


class Session:
    """One browser-like session of a Bokeh/Panel app.

    Parameters
    ----------
    url : str
        The app's page, e.g. ``http://127.0.0.1:8080/app``.
    source : str
        ``name`` of the ColumnDataSource whose new data marks an update as done.
    slider_title : str
        Start of the title of the Slider that :meth:`change` moves.
    """

    def __init__(self, url: str, source: str = "time_fast", slider_title: str = "Load inertia"):
        self.url, self.source_name, self.slider_title = url, source, slider_title
        self.ws = None
        self._inbox: asyncio.Queue = asyncio.Queue()
        self._reader = None
        self.source_id = self.slider_id = None
        self.doc = None

    async def open(self, timeout: float = 60.0, before_connect=None) -> None:
        """Load the page, connect the websocket, pull the document and report it ready.

        ``before_connect(session_id)``: an async callable awaited between the page and the
        websocket (a browser that is slow to load the page's scripts)."""
        # a browser per session: no client-side queue of page loads (tornado's default is 10)
        http = AsyncHTTPClient(max_clients=1000)
        page = await http.fetch(self.url, request_timeout=timeout)
        token = _TOKEN.search(page.body.decode())
        if token is None:
            raise ProtocolError("no session token in the page")
        cookies = [c.split(";")[0] for c in page.headers.get_list("Set-Cookie")]
        if before_connect is not None:
            await before_connect(get_session_id(token.group(1)))
        parts = urllib.parse.urlsplit(self.url)
        ws_url = urllib.parse.urlunsplit(("ws", parts.netloc, parts.path.rstrip("/") + "/ws", "", ""))
        headers = {"Origin": f"http://{parts.netloc}"}
        if cookies:
            headers["Cookie"] = "; ".join(cookies)
        self.ws = await websocket_connect(HTTPRequest(ws_url, headers=headers,
                                                      request_timeout=timeout),
                                          subprotocols=["bokeh", token.group(1)])
        # browsers send without Nagle's delay; without this each 3-frame message from here
        # would wait ~40 ms for the server's delayed ACK
        self.ws.protocol.set_nodelay(True)
        self._reader = asyncio.ensure_future(self._read())
        await self._expect("ACK", timeout)
        await self._send("PULL-DOC-REQ", {})
        _, content = await self._expect("PULL-DOC-REPLY", timeout)
        # the pulled document and the patches that completed it, as JSON (find models in it:
        # find_models); the app builds its page in steps, so a client as quick as this one
        # may pull it before the plots and the controls are in it
        self.doc = [json.loads(content)["doc"]]
        # drawn (BokehJS says so once it has rendered the pulled document; a page built in
        # steps sends the rest after it)
        await self._send("PATCH-DOC", {"events": [{
            "kind": "MessageSent", "msg_type": "bokeh_event",
            "msg_data": {"type": "event", "name": "document_ready", "values": {"type": "map"}}}]})
        built = BUILT in content or BUILDING not in content   # (an app built at once)
        deadline = time.perf_counter() + timeout
        while not built:
            try:
                _, content = await self._expect("PATCH-DOC", deadline - time.perf_counter())
            except (TimeoutError, asyncio.TimeoutError):
                raise ProtocolError("the page was not built in time") from None
            self.doc.append(json.loads(content))
            built = BUILT in content
        src = _find(self.doc, lambda m: m.get("name") == "ColumnDataSource"
                    and m.get("attributes", {}).get("name") == self.source_name, [])
        sliders = _find(self.doc, lambda m: m.get("name") == "Slider" and str(
            m.get("attributes", {}).get("title", "")).startswith(self.slider_title), [])
        if not src or not sliders:
            raise ProtocolError(f"document lacks {self.source_name!r} or the slider")
        self.source_id, self.slider_id = src[0]["id"], sliders[0]["id"]
        self._marker = re.compile(r'"id":\s*"%s"' % re.escape(self.source_id))

    async def change(self, value: float, timeout: float = 60.0) -> float:
        """Set the slider's value; returns seconds until the source's new data has arrived."""
        t0 = time.perf_counter()
        await self._send("PATCH-DOC", {"events": [{
            "kind": "ModelChanged", "model": {"id": self.slider_id}, "attr": "value",
            "new": value}]})
        deadline = t0 + timeout
        while True:
            msgtype, content = await self._next(deadline - time.perf_counter())
            if msgtype == "PATCH-DOC" and self._marker.search(content):
                return time.perf_counter() - t0
            if msgtype == "ERROR":
                raise ProtocolError(content[:200])

    def has_data(self) -> bool:
        """The pulled document's source (``time_fast``) holds data (not an empty placeholder)."""
        src = _find(self.doc, lambda m: m.get("id") == self.source_id and "attributes" in m, [])
        return any(_has_rows(m["attributes"].get("data")) for m in src)

    async def wait_data(self, timeout: float = 60.0, fail: str | None = None) -> None:
        """Return once the source's data is there: in the pulled document, or else the first
        ``PATCH-DOC`` that carries it (an app that computes the first data off its event loop).
        ``fail``: as in :meth:`wait_patch`."""
        if not self.has_data():
            await self.wait_patch(self._marker.pattern, timeout, fail=fail)

    async def set_value(self, model_id: str, attr: str, value) -> None:
        """Change one property of a model, as a widget in the page does (no waiting)."""
        await self._send("PATCH-DOC", {"events": [{
            "kind": "ModelChanged", "model": {"id": model_id}, "attr": attr, "new": value}]})

    async def send_event(self, name: str, model_id: str | None = None, **values) -> None:
        """Send a Bokeh UI event (``button_click``, ``tap``...) as BokehJS does.

        ``model_id`` is the model the event is about (a ``ModelEvent``'s ``model``); other
        keyword arguments are the event's own values (e.g. ``x=..., y=...`` of a tap).
        """
        entries = ([["model", {"id": model_id}]] if model_id is not None else []) + \
            [[k, v] for k, v in values.items()]
        await self._send("PATCH-DOC", {"events": [{
            "kind": "MessageSent", "msg_type": "bokeh_event",
            "msg_data": {"type": "event", "name": name,
                         "values": {"type": "map", "entries": entries}}}]})

    async def click(self, button_id: str) -> None:
        """Press a Button (the ``button_click`` event on its model; no waiting)."""
        await self.send_event("button_click", button_id)

    async def wait_patch(self, pattern: str, timeout: float = 60.0, fail: str | None = None) -> str:
        """Wait for a ``PATCH-DOC`` whose content matches the regex ``pattern``; returns it.

        Messages before it are dropped. With ``fail``, a patch matching that regex first
        raises :class:`ProtocolError` (e.g. the app's own error text).
        """
        want, bad = re.compile(pattern), re.compile(fail) if fail else None
        deadline = time.perf_counter() + timeout
        while True:
            msgtype, content = await self._next(deadline - time.perf_counter())
            if msgtype == "ERROR":
                raise ProtocolError(content[:200])
            if msgtype != "PATCH-DOC":
                continue
            if bad is not None and (m := bad.search(content)):
                raise ProtocolError(f"the server sent {content[m.start():m.start() + 160]!r}")
            if want.search(content):
                return content

    async def open_tab(self, title: str, expect: str | None = None,
                       timeout: float = 60.0) -> dict | None:
        """Open the tab titled ``title`` (``Tabs.active`` of the Tabs that has it).

        With ``expect`` (a regex), wait for the server's patch that matches it (Panel fills a
        lazily built tab then) and return it parsed; else return None without waiting.
        """
        for tabs in find_models(self.doc, "Tabs"):
            titles = [p.get("attributes", {}).get("title") if isinstance(p, dict) else None
                      for p in tabs.get("attributes", {}).get("tabs", [])]
            if title in titles:
                await self.set_value(tabs["id"], "active", titles.index(title))
                if expect is None:
                    return None
                return json.loads(await self.wait_patch(expect, timeout))
        raise ProtocolError(f"no tab {title!r} in the document")

    async def close(self) -> None:
        if self.ws is not None:
            self.ws.close()
        if self._reader is not None:
            self._reader.cancel()

    # -- wire --------------------------------------------------------------
    async def _send(self, msgtype: str, content: dict) -> None:
        header = json.dumps({"msgid": f"c{next(_ids)}", "msgtype": msgtype})
        for frame in (header, "{}", json.dumps(content)):
            await self.ws.write_message(frame)

    async def _read(self) -> None:
        """Assemble frames into (msgtype, content text); buffers are read and dropped."""
        try:
            while True:
                header = await self.ws.read_message()
                if header is None:
                    break
                head = json.loads(header)
                await self.ws.read_message()              # metadata
                content = await self.ws.read_message()
                for _ in range(2 * head.get("num_buffers", 0)):
                    await self.ws.read_message()
                await self._inbox.put((head["msgtype"], content))
        finally:
            await self._inbox.put(("CLOSED", ""))

    async def _next(self, timeout: float):
        if timeout <= 0:
            raise TimeoutError("no update in time")
        msgtype, content = await asyncio.wait_for(self._inbox.get(), timeout)
        if msgtype == "CLOSED":
            raise ProtocolError("the server closed the connection")
        return msgtype, content

    async def _expect(self, want: str, timeout: float):
        deadline = time.perf_counter() + timeout
        while True:
            msgtype, content = await self._next(deadline - time.perf_counter())
            if msgtype == want:
                return msgtype, content
            if msgtype == "ERROR":
                raise ProtocolError(content[:200])


async def session_run(url: str, changes: int, think: float, latencies: list, errors: list,
                      rng=None, hold: asyncio.Event | None = None) -> None:
    """Open a session, make ``changes`` slider changes with ``think`` s (mean) between them.

    Latencies (s) and errors (text) are appended to the given lists; nothing is raised.
    With ``rng`` (a ``random.Random``) the pause is uniform in [0.5, 1.5] x ``think``.
    With ``hold`` the session stays open until the event is set (concurrent sessions).
    """
    s = Session(url)
    try:
        await s.open()
        for i in range(changes):
            if think > 0:
                await asyncio.sleep(think * (rng.uniform(0.5, 1.5) if rng else 1.0))
            latencies.append(await s.change(round(-0.3 + 0.03 * i, 2)))
        if hold is not None:
            await hold.wait()
    except Exception as exc:  # noqa: BLE001 - every failure is counted, not raised
        errors.append(f"{type(exc).__name__}: {exc}"[:200])
    finally:
        await s.close()


def find_models(node, kind: str, **attributes) -> list[dict]:
    """Models of type ``kind`` in a document or patch JSON whose attributes have the given
    values, e.g. ``find_models(doc, "Button", label="Compute maps")``. ``kind`` also matches
    the last part of a dotted type name (Panel's ``panel.models.widgets.Button``)."""
    return _find(node, lambda m: str(m.get("name")).rsplit(".", 1)[-1] == kind and all(
        m.get("attributes", {}).get(k) == v for k, v in attributes.items()), [])


def _has_rows(data) -> bool:
    """A serialized ColumnDataSource ``data`` whose first column is not empty."""
    entries = data.get("entries") if isinstance(data, dict) and data.get("type") == "map" \
        else list(data.items()) if isinstance(data, dict) else []
    if not entries:
        return False
    column = entries[0][1]
    if isinstance(column, dict) and column.get("type") == "ndarray":
        return bool(column.get("shape")) and column["shape"][0] > 0
    return bool(column)


async def page_time(url: str, timeout: float = 60.0) -> float:
    """A new visitor's page: ``GET`` the page, open the websocket and pull the document, until
    the time responses' data is there (:meth:`Session.open`, :meth:`Session.wait_data`);
    seconds. Raises on failure."""
    s = Session(url)
    t0 = time.perf_counter()
    try:
        await s.open(timeout)
        await s.wait_data(timeout - (time.perf_counter() - t0))
        return time.perf_counter() - t0
    finally:
        await s.close()


def run_in_thread(coro, timeout: float = 300.0):
    """Run a coroutine on an event loop of its own thread and return its result (re-raising its
    error): for callers whose thread may already run a loop (Playwright's sync API holds one)."""
    import asyncio
    import threading

    out = {}

    def target():
        try:
            out["value"] = asyncio.run(coro)
        except BaseException as exc:     # noqa: BLE001 - re-raised below
            out["error"] = exc
    worker = threading.Thread(target=target)
    worker.start()
    worker.join(timeout)
    if "error" in out:
        raise out["error"]
    return out.get("value")
