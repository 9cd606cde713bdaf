"""Protocol fuzzer: every widget of the live document gets bad values over the real websocket.

One ``panel serve app/`` of its own (its log is read case by case), one browser-like protocol
session (``benchmarks/protocol_client.py``: page, websocket, ``PULL-DOC``, ``document_ready``).
The widgets are not listed by hand: after every tab has been opened once (the tabs build their
content when first shown), every model of the document is classified by its Bokeh class
(:func:`kind_of`), and each input widget gets the bad values of its kind (:data:`BAD_VALUES`,
the readable table). A model with a ``value`` or ``active`` property of a kind the table does
not know fails :func:`test_every_input_widget_of_the_document_is_fuzzed`.

Each (widget, bad value) is one ``PATCH-DOC`` with a ``ModelChanged`` event, as BokehJS sends
it (one session for all ~340 cases, in turn over the widgets so that two cases in a row never
share a notice). The client then polls for the server's answer, never sleeping a fixed time:
the ``OK``/``ERROR`` reply to that message, then ``SERVER-INFO-REQ`` round trips until two in
a row bring no patch and either the expected answer is there or nothing more came for
:data:`QUIET_WINDOW` s (:data:`NO_ANSWER_WINDOW` while nothing came at all: Panel handles most
widget changes on a 50 ms timer). Checked per case:

1. **log**: no ``Traceback``, ``ERROR`` or ``error handling message`` in what the server
   wrote since the send;
2. **value in use**: the widget's property as the client holds it afterwards (the value it
   sent, then every patch of the server) equals the value in use before the send, and the
   server moved no other widget's value (the state did not change);
3. **notice**: the notice pane (``.tm-notice``) was rewritten during the case and one of its
   paragraphs names the control's label (the label of the dashboard control the widget belongs
   to, from ``twomass_app.controls.ControlsView``; else the widget's own title or label).

Where the checks are waived (the table says so row by row):

- values of a JSON type Bokeh's property validation refuses (:func:`bokeh_refuses`, asked of
  Bokeh itself: ``null``, a string or a boolean for a slider's value or range, a string or a
  boolean for a number input, anything but true/false for a checkbox, NaN, a string, a
  boolean or a fraction for a radio group's index, those and ``null`` for a tab bar's index,
  a number for a file's content) never reach Panel or the app: the server answers ``ERROR``
  and writes one log line (``compat.quiet_refused_client_values``). No notice is required;
  1 and 2 are, and 2 is judged on the server's copy (what the session's views use and a reload
  gets): the server never took the value. A browser cannot send such a value, so the client
  copy this fuzzer keeps is its own
  (:func:`test_bokeh_refuses_exactly_the_values_of_the_wrong_type` checks the prediction);
- ``value_throttled`` is not read by the app (Panel keeps it apart from ``value``): 1, and 2
  on ``value`` (the value in use does not move), no notice;
- a slider's ``start``/``end`` and a disabled control's ``disabled``: 1 and 2 (the range, the
  disabled state, put back), no notice;
- crafted protocol events (an event for a model of the wrong type, an unknown model, property
  or event): 1 and nothing moved, no notice.

Events on disabled controls: a value in range sent to every disabled slider (r while ``slow r
= p`` is checked, H, and the torque limit once ``no torque limit`` has been checked: each
checkbox is switched once to find what it disables), ``disabled: false`` sent to the same
sliders, and a second click on each button that disables itself while it works (Compute maps):
the click must not start a second run, and a notice must name the button; a click on Undo or
Redo while it is disabled (nothing to go back or forward to): nothing may move, and a notice
must name the button (the history's buttons are not clicked while enabled: that is a change
of state, and every case compares with the state before it). Taps with bad
coordinates on every figure that listens to taps (the robustness maps, once computed).

Parameter files (the file input, as the browser sends a chosen file: ``mime_type``,
``filename``, base64 ``value``): the input must be cleared afterwards (a ``clear_input`` event)
and a notice name the file; nothing may move.

A case that changes the state (a bad value the app took) is undone afterwards by selecting the
preset in use (and re-sending any value still off), so that the next case starts from the same
state; what could not be undone is reported with the case. Every failing case, with its log
excerpt or what the client saw, is also written to ``fuzz_report.txt`` next to the server log
(the path is printed). ``TWOMASS_FUZZ_APP=<dir>`` serves another app directory.

Run: ``python -m pytest tests/test_app_fuzz.py -q`` (one server, ~1 min).
"""
from __future__ import annotations

import asyncio
import base64
import html
import itertools
import json
import math
import os
import re
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import bokeh.models as bm
import bokeh.plotting  # noqa: F401 - registers Figure (class lookup by name)
import panel.models  # noqa: F401 - registers Panel's Bokeh models (class lookup by name)
import pytest
from bokeh.model import Model
from conftest import serve_panel
from protocol_client import Session, _find
from test_app_protocol import INF, NAN, NINF, _run

pytestmark = pytest.mark.browser     # needs a served app (no browser, but the same kind of fixture)

BIG_INT = 10 ** 400                  # a JSON integer literal of 401 digits: float() overflows
LONG = "x" * 10_000

# -- the table: which bad values go to which kind of widget ---------------------------------------
#: kind -> property -> [(label, value on the wire)]. A value is a JSON value as BokehJS writes it
#: (NaN and ±inf as Bokeh's typed numbers), or a function of the model's attributes.
BAD_NUMBERS = [("nan", NAN), ("+inf", INF), ("-inf", NINF), ("1e308", 1e308),
               ("-1e308", -1e308), ("int400", BIG_INT)]
BAD_VALUES = {
    "slider": {
        "value": BAD_NUMBERS + [("null", None), ("'abc'", "abc"), ("true", True)],
        "value_throttled": [("nan", NAN)],
        "start": [("nan", NAN)],
        "end": [("'abc'", "abc")],
    },
    "number input": {
        "value": BAD_NUMBERS + [("null", None), ("'abc'", "abc"), ("true", True),
                                ("low-1", lambda a: a["low"] - 1),
                                ("high*10", lambda a: a["high"] * 10)],
    },
    "checkbox": {"active": [("null", None), ("'yes'", "yes"), ("1", 1)]},
    "radio": {"active": [("7", 7), ("-1", -1), ("int400", BIG_INT), ("null", None),
                         ("nan", NAN), ("'1'", "1"), ("true", True), ("1.5", 1.5)]},
    "select": {"value": [("'no such option'", "no such option"), ("''", ""), ("null", None),
                         ("5", 5), ("nan", NAN), ("[]", []), ("10k chars", LONG),
                         ("'<b>html</b>'", "<b>html</b>")]},
    "tabs": {"active": [("99", 99), ("-1", -1), ("int400", BIG_INT), ("null", None),
                        ("'1'", "1"), ("1.5", 1.5)]},
    # toggle buttons (the columns shown): indices out of range, not a list, none, all four
    "check group": {"active": [("[7]", [7]), ("[-1]", [-1]), ("null", None), ("'1'", "1"),
                               ("[1.5]", [1.5]), ("none", []), ("all four", [0, 1, 2, 3])]},
}
#: Bokeh classes of each kind (the first that matches wins; a widget of another class with a
#: ``value`` or ``active`` property is reported as not fuzzed).
KIND_CLASSES = [("slider", bm.AbstractSlider), ("number input", bm.NumericInput),
                ("checkbox", bm.Checkbox), ("radio", bm.RadioButtonGroup),
                ("check group", bm.CheckboxButtonGroup),
                ("select", bm.Select), ("file", bm.FileInput), ("tabs", bm.Tabs)]
#: Properties whose bad values the app does not read: (1) and (2) only, on ``CHECKED_ON``.
NO_NOTICE_PROPS = {"value_throttled", "start", "end"}
CHECKED_ON = {"value_throttled": "value"}

#: A parameter file as the browser sends it: (label, filename, mime type, value).
_B64 = lambda data: base64.b64encode(data).decode()   # noqa: E731
FILE_CASES = [
    ("not base64", "bad.json", "application/json", "%%% not base64 %%%"),
    ("not UTF-8", "latin.json", "application/json", _B64(b"\xff\xfe{\x00")),
    ("not JSON", "text.json", "application/json", _B64(b"hello, world")),
    ("a JSON list", "list.json", "application/json", _B64(b"[1, 2, 3]")),
    ("bad values", "values.json", "application/json", _B64(json.dumps(   # none is clamped
        {"inertia_ratio": "NaN", "t_end": None, "err_JL": "abc", "view": "sideways",
         "no_such_field": 1}).encode())),
    ("too large", "big.json", "application/json", _B64(b'{"t_end": 50' + b" " * 100_000 + b"}")),
    ("empty", "empty.json", "application/json", ""),
    ("list of files", ["a.json"], ["application/json"], [_B64(b"not json")]),
    ("content a number", "num.json", "application/json", 5),
]
#: Taps on a figure that listens to taps: (label, {event value: wire value}).
TAP_CASES = [
    ("x=nan", {"x": NAN, "y": 0.0}), ("x=+inf", {"x": INF, "y": 0.0}),
    ("y=-inf", {"x": 0.0, "y": NINF}), ("x=1e308", {"x": 1e308, "y": 0.0}),
    ("x='abc'", {"x": "abc", "y": 0.0}), ("y=null", {"x": 0.0, "y": None}),
    ("x outside (10)", {"x": 10.0, "y": 0.0}), ("y outside (5)", {"x": 0.0, "y": 5.0}),
    ("no x, no y", {}),
]
PROTOCOL_CASES = ["button_click on a slider", "tap on a slider", "unknown event name",
                  "ModelChanged of an unknown model", "ModelChanged of an unknown property"]
DISABLED_CASES = ["a value in range", "disabled=false"]

#: A server that sent nothing for this long (s) after the reply has answered (Panel's own timer
#: for a widget change is 50 ms); a case whose expected answer came returns at once.
QUIET_WINDOW = 0.15
NO_ANSWER_WINDOW = 0.3   # ... and this long while nothing at all has come since the reply
ERROR_WINDOW = 0.05      # after an ERROR reply (Bokeh refused the message: no Panel timer runs)
#: ... and this long while ``done()`` does not hold yet (the value in use not back, or the
#: notice not shown): on a loaded machine (CI builds a Docker image meanwhile) the server's
#: answer to a refused select value or tab came after more than 0.3 s
OWED_WINDOW = 5.0
POLL = 0.02

#: Properties compared before and after a case (the state and what the widgets show of it).
TRACKED = ("value", "active", "start", "end", "low", "high", "disabled")


def _rows():
    """Every row of the table as (row id, kind, property, label, value)."""
    out = []
    for kind, props in BAD_VALUES.items():
        for attr, values in props.items():
            for label, value in values:
                out.append((f"{kind}.{attr}={label}", kind, attr, label, value))
    out += [(f"disabled: {c}", "disabled", None, c, None) for c in DISABLED_CASES]
    out += [("button: click while disabled", "button", None, "click", None)]
    out += [(f"file: {c[0]}", "file", "value", c[0], c) for c in FILE_CASES]
    out += [(f"tap: {c[0]}", "tap", None, c[0], c[1]) for c in TAP_CASES]
    out += [(f"protocol: {c}", "protocol", None, c, None) for c in PROTOCOL_CASES]
    return out


ROWS = _rows()
REPRESENTATIVE = {"slider": bm.Slider, "number input": bm.Spinner, "checkbox": bm.Checkbox,
                  "radio": bm.RadioButtonGroup, "select": bm.Select, "tabs": bm.Tabs,
                  "file": bm.FileInput, "check group": bm.CheckboxButtonGroup}


def decode(v):
    """A wire value as Python sees it (Bokeh's typed numbers to floats)."""
    if isinstance(v, dict) and v.get("type") == "number":
        return float(v["value"])
    return v


def bokeh_refuses(cls, attr, value) -> bool:
    """True when Bokeh's validation of ``cls.attr`` refuses the value (an ERROR reply)."""
    return not cls.lookup(attr).property.is_valid(decode(value))


def _row_refused(row) -> bool:
    rid, kind, attr, label, value = row
    if kind == "file":
        return any(bokeh_refuses(bm.FileInput, a, v) for a, v in
                   (("filename", value[1]), ("mime_type", value[2]), ("value", value[3])))
    cls = REPRESENTATIVE.get(kind)
    return bool(cls and attr and not callable(value) and bokeh_refuses(cls, attr, value))


def _needs_notice(row) -> bool:
    rid, kind, attr, label, value = row
    if kind == "protocol" or attr in NO_NOTICE_PROPS or rid == "disabled: disabled=false":
        return False
    return not _row_refused(row)


def kind_of(name: str) -> str | None:
    """The table's kind of a model type name; None for a model that is not a control."""
    cls = Model.model_class_reverse_map.get(name)
    if cls is None:
        return None
    for kind, base in KIND_CLASSES:
        if issubclass(cls, base):
            return kind
    if issubclass(cls, bm.AbstractButton):
        return "button"
    if issubclass(cls, bm.Widget) and ({"value", "active"} & set(cls.properties())):
        return "unknown"
    return None


def same(a, b) -> bool:
    a, b = decode(a), decode(b)
    if isinstance(a, float) and isinstance(b, float):
        return (math.isnan(a) and math.isnan(b)) or a == b or math.isclose(a, b, rel_tol=1e-9,
                                                                             abs_tol=1e-12)
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and not isinstance(a, bool) and not isinstance(b, bool):
        if isinstance(a, int) and isinstance(b, int):
            return a == b
        try:
            return same(float(a), float(b))
        except OverflowError:              # int400 against a float
            return False
    return type(a) is type(b) and a == b


def short(v, n=80) -> str:
    v = decode(v)
    text = "int400" if v == BIG_INT and type(v) is int else repr(v)
    return text if len(text) <= n else text[:n] + "…"


def paragraphs(notice_html) -> list[str]:
    """The texts of a notice pane's paragraphs (Panel sends the pane's HTML escaped)."""
    if not isinstance(notice_html, str):
        return []
    inner = html.unescape(notice_html)
    return [html.unescape(re.sub(r"<[^>]+>", "", p)) for p in
            re.findall(r"<p>(.*?)</p>", inner, flags=re.S)]


# -- the client --------------------------------------------------------------------------------
_ids = itertools.count(1)


class Fuzzer(Session):
    """A protocol session that keeps two copies of the document: the browser's (the values it
    sent, then the server's patches) and the server's (a sent value counts once the server
    answered OK), and the replies to each message by its id."""

    def __init__(self, url: str, log_path: Path):
        super().__init__(url)
        self.log_path = log_path
        self.client: dict[str, dict] = {}
        self.server: dict[str, dict] = {}
        self.names: dict[str, str] = {}
        self.events: list[dict] = []          # every event of every server patch, in order
        self.answers: dict[str, tuple[str, str]] = {}
        self.patches = 0
        self._sent: dict[str, list] = {}

    # -- wire ----------------------------------------------------------------------------------
    async def _write(self, msgtype: str, content: dict, events=()) -> str:
        msgid = f"fz{next(_ids)}"
        self._sent[msgid] = list(events)
        header = json.dumps({"msgid": msgid, "msgtype": msgtype})
        for frame in (header, "{}", json.dumps(content)):
            await self.ws.write_message(frame)
        return msgid

    async def _send(self, msgtype: str, content: dict) -> None:   # Session.open's messages
        await self._write(msgtype, content)

    async def _read(self) -> None:
        """Frames -> messages; each one updates the copies. TCP_QUICKACK after every frame: the
        server writes a message as 3 frames without TCP_NODELAY, and the client's delayed ACK
        would hold each one back 40 ms."""
        sock = self.ws.protocol.stream.socket

        def quick_ack():
            try:
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_QUICKACK, 1)
            except (AttributeError, OSError):
                pass
        try:
            while True:
                quick_ack()
                header = await self.ws.read_message()
                if header is None:
                    break
                head = json.loads(header)
                quick_ack()
                await self.ws.read_message()              # metadata
                quick_ack()
                content = await self.ws.read_message()
                for _ in range(2 * head.get("num_buffers", 0)):
                    quick_ack()
                    await self.ws.read_message()
                self._absorb(head, content)
                await self._inbox.put((head["msgtype"], content))
        finally:
            await self._inbox.put(("CLOSED", ""))

    def _absorb(self, head: dict, content: str) -> None:
        msgtype = head["msgtype"]
        if msgtype == "PULL-DOC-REPLY":
            self._define(json.loads(content)["doc"])
        elif msgtype == "PATCH-DOC":
            self.patches += 1
            for ev in json.loads(content).get("events", []):
                self._define(ev)
                mid = (ev.get("model") or {}).get("id")
                if ev.get("kind") == "ModelChanged" and mid:
                    for view in (self.client, self.server):
                        view.setdefault(mid, {})[ev["attr"]] = ev["new"]
                self.events.append(ev)
        if "reqid" in head:
            self.answers[head["reqid"]] = (msgtype, content)
            if msgtype == "OK":
                for ev in self._sent.pop(head["reqid"], []):
                    if ev.get("kind") == "ModelChanged" and ev["model"]["id"] in self.server:
                        self.server[ev["model"]["id"]][ev["attr"]] = ev["new"]

    def _define(self, node) -> None:
        for m in _find(node, lambda m: "id" in m and "name" in m, []):
            if m["id"] not in self.names:
                self.names[m["id"]] = m["name"]
                self.client[m["id"]] = dict(m.get("attributes", {}))
                self.server[m["id"]] = dict(m.get("attributes", {}))

    # -- reading the copies --------------------------------------------------------------------
    def get(self, view: dict, mid: str, attr: str):
        attrs = view.get(mid, {})
        if attr in attrs:
            return attrs[attr]
        cls = Model.model_class_reverse_map.get(self.names.get(mid, ""))
        if cls is None or attr not in cls.properties():
            return None
        default = cls.lookup(attr).class_default(cls)
        return None if type(default).__name__ == "UndefinedType" else default

    def text(self, mid: str) -> str:
        """The model's title, label or labels (for names), resolving a Title model."""
        for attr in ("title", "label"):
            v = self.get(self.server, mid, attr)
            if isinstance(v, dict) and "id" in v:
                v = self.get(self.server, v["id"], "text")
            if isinstance(v, str) and v:
                return v
        labels = self.get(self.server, mid, "labels")
        if labels:
            return " / ".join(labels)
        tabs = self.get(self.server, mid, "tabs")
        if tabs:
            return "tabs " + " / ".join(str(self.get(self.server, t["id"], "title")) for t in tabs)
        return ""

    def of_kind(self, *kinds) -> list[str]:
        return [mid for mid, name in self.names.items() if kind_of(name) in kinds]

    def snapshot(self) -> dict:
        return {(mid, a): self.get(self.server, mid, a)
                for mid in self.of_kind(*(k for k in REPRESENTATIVE if k != "file"))
                for a in TRACKED if a in self._props(mid)}

    def _props(self, mid):
        cls = Model.model_class_reverse_map.get(self.names[mid])
        return set(cls.properties()) if cls else set()

    # -- waiting -------------------------------------------------------------------------------
    async def _until_answered(self, msgid: str, deadline: float) -> None:
        loop = asyncio.get_running_loop()
        while msgid not in self.answers:
            await self._next(deadline - loop.time())

    async def settle(self, timeout: float = 60.0, until=None, done=None,
                     window: float = QUIET_WINDOW,
                     first_window: float = NO_ANSWER_WINDOW) -> None:
        """Poll the server (SERVER-INFO-REQ round trips) until it has answered.

        It has answered when two round trips in a row bring no patch and either ``done()``
        holds (the answer expected: return at once) or no patch came for ``window`` s since
        the last one (``first_window`` s while none has come at all: Panel handles a change of
        most widgets on a 50 ms timer, so nothing comes before it; :data:`OWED_WINDOW` s while
        ``done()`` does not hold). ``until()``, if given, must
        hold as well (e.g. a computation has ended). Once quiet, the client waits at most
        ``POLL`` s for a message between round trips.
        """
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        quiet, last, answered = 0, loop.time(), False
        while True:
            before = self.patches
            probe = await self._write("SERVER-INFO-REQ", {})
            await self._until_answered(probe, deadline)
            now = loop.time()
            if self.patches != before:
                quiet, last, answered = 0, now, True
            else:
                quiet += 1
            if quiet >= 2 and (until is None or until()):
                finished = done is not None and done()
                quiet_for = window if answered else first_window
                if done is not None and not finished:   # an answer is owed: a loaded server
                    quiet_for = max(quiet_for, OWED_WINDOW)   # may send it late
                if finished or now - last >= quiet_for:
                    return
            if now > deadline:
                raise TimeoutError(f"the server did not settle within {timeout:g} s")
            if quiet >= 2:
                try:
                    await self._next(min(POLL, max(deadline - now, 0.001)))
                except (TimeoutError, asyncio.TimeoutError):
                    pass

    async def patch(self, events: list, timeout: float = 60.0, until=None, done=None,
                    first_window: float = NO_ANSWER_WINDOW):
        """Send one PATCH-DOC as BokehJS does (the client's copy takes the values at once) and
        wait for the reply and the server's answer (:meth:`settle`). Returns (reply type,
        reply text)."""
        loop = asyncio.get_running_loop()
        for ev in events:
            if ev.get("kind") == "ModelChanged" and ev["model"]["id"] in self.client:
                self.client[ev["model"]["id"]][ev["attr"]] = ev["new"]
        msgid = await self._write("PATCH-DOC", {"events": events}, events)
        await self._until_answered(msgid, loop.time() + timeout)
        if self.answers[msgid][0] == "ERROR":     # refused by Bokeh: Panel never saw it
            await self.settle(timeout, until, done, ERROR_WINDOW, ERROR_WINDOW)
        else:
            await self.settle(timeout, until, done, first_window=first_window)
        return self.answers[msgid]

    async def set(self, mid: str, attr: str, value, **kw):
        return await self.patch([changed(mid, attr, value)], **kw)

    def log_size(self) -> int:
        return self.log_path.stat().st_size

    def log_since(self, offset: int) -> str:
        with open(self.log_path, "rb") as f:
            f.seek(offset)
            return f.read().decode(errors="replace")


def changed(mid, attr, value) -> dict:
    return {"kind": "ModelChanged", "model": {"id": mid}, "attr": attr, "new": value}


def bokeh_event(name: str, values: dict) -> dict:
    """A UI event (button_click, tap, ...) as BokehJS sends it."""
    entries = [[k, v] for k, v in values.items()]
    return {"kind": "MessageSent", "msg_type": "bokeh_event", "msg_data": {
        "type": "event", "name": name, "values": {"type": "map", "entries": entries}}}


def tap_event(mid: str, coords: dict) -> dict:
    mods = {"type": "map", "entries": [["shift", False], ["ctrl", False], ["alt", False]]}
    return bokeh_event("tap", {"model": {"id": mid}, "sx": 100.0, "sy": 100.0, **coords,
                               "modifiers": mods})


# -- one case ------------------------------------------------------------------------------------
@dataclass
class Result:
    row: str
    case: str
    names: list
    needs_notice: bool
    answer: str = ""
    error: str = ""
    expected: object = None
    seen: object = None
    value_problem: str = ""
    moved: list = field(default_factory=list)
    notice: list = field(default_factory=list)
    notice_fresh: bool = False
    notice_history: list = field(default_factory=list)    # every text the pane got, in order
    log: str = ""
    note: str = ""
    seconds: float = 0.0
    log_offset: int = 0
    restore_seconds: float = 0.0

    def log_problem(self) -> str:
        bad = [w for w in ("Traceback", "ERROR", "error handling message") if w in self.log]
        return f"{', '.join(bad)} in the log:\n{_excerpt(self.log)}" if bad else ""

    def notice_problem(self) -> str:
        named = [p for p in self.notice if any(n.lower() in p.lower() for n in self.names)]
        if self.notice_fresh and named:
            return ""
        earlier = [t for t in self.notice_history
                   if any(n.lower() in p.lower() for n in self.names for p in t)]
        if earlier:
            return (f"a notice named it ({' | '.join(earlier[-1])[:200]!r}) but the pane was "
                    f"then rewritten: it ends as {' | '.join(self.notice)[:200]!r}")
        why = ("no notice" if not self.notice else
               "the notice was not rewritten by this case" if not self.notice_fresh else
               f"no paragraph names {' / '.join(map(repr, self.names))}")
        return f"{why}; notice pane: {' | '.join(self.notice)[:300]!r}"

    def in_use_problem(self) -> str:
        out = [self.value_problem] if self.value_problem else []
        out += [f"the server moved {m}" for m in self.moved]
        return "; ".join(out)

    def describe(self) -> str:
        return f"{self.case} [reply {self.answer}{': ' + self.error if self.error else ''}]" + (
            f" ({self.note})" if self.note else "")


def _excerpt(log: str, n: int = 2500) -> str:
    """The log's error lines: for each traceback the line before it, the frames in the app or
    in ``twomass`` (not in the libraries) and the exception; long lines cut."""
    lines = [ln for ln in log.splitlines() if ln.strip()]
    out, i = [], 0
    while i < len(lines):
        ln = lines[i]
        if ln.startswith("Traceback"):
            j = i + 1
            while j < len(lines) and (lines[j].startswith(" ") or lines[j].startswith("\t")):
                j += 1
            frames = [lines[k].strip() for k in range(i + 1, j)
                      if lines[k].lstrip().startswith("File") and ("/app/" in lines[k]
                                                                  or "twomass" in lines[k])]
            out += [f"    {f}" for f in frames]
            if j < len(lines):
                out.append(f"    {lines[j]}")
            i = j + 1
            continue
        if any(w in ln for w in ("ERROR", "error handling message", "Exception")) or (
                i + 1 < len(lines) and lines[i + 1].startswith("Traceback")):
            out.append(ln)
        i += 1
    text = "\n".join(ln if len(ln) <= 300 else ln[:300] + "…" for ln in out)
    return text if len(text) <= n else text[:n] + "\n…"


class Run:
    """The whole fuzz in one session: setup, cases, restores; ``results`` per case."""

    def __init__(self, c: Fuzzer, labels: dict):
        self.c, self.labels = c, labels
        self.results: list[Result] = []
        self.baseline: dict = {}
        self.notice_id = None
        self.preset_id = None
        self.problems: list[str] = []        # setup problems (reported by a test)
        self.enumerated: dict[str, list[str]] = {}
        self.log_offset = 0

    # -- names --------------------------------------------------------------------------------
    def names(self, mid: str) -> list[str]:
        kind = kind_of(self.c.names[mid])
        own = self.c.text(mid)
        if kind == "tabs":
            titles = [self.c.get(self.c.server, t["id"], "title") for t in
                      self.c.get(self.c.server, mid, "tabs") or []]
            return ["tab"] + [t for t in titles if t]
        if kind == "file":
            return ["In the file", "parameter file"] + ([own] if own else [])
        for text, label in self.labels.items():
            if own == text or (own and own.startswith(text)):
                return [label]
        return [own] if own else [self.c.names[mid]]

    # -- a case -------------------------------------------------------------------------------
    async def case(self, row: str, case: str, names, needs_notice: bool, events: list, *,
                   model: str | None = None, attr: str | None = None, expected=None,
                   until=None, timeout: float = 60.0, judge_server: bool = False) -> Result:
        c = self.c
        r = Result(row, case, list(names), needs_notice)
        before = self.baseline
        offset = r.log_offset = c.log_size()
        first_event = len(c.events)
        t0 = time.perf_counter()

        def observe() -> bool:
            """Fill in what the client sees now; True when every check of the case passes."""
            if model is not None and attr is not None:
                r.expected = before.get((model, attr)) if expected is None else expected
                r.seen = c.get(c.server if judge_server else c.client, model, attr)
                r.value_problem = "" if same(r.seen, r.expected) else (
                    f"{attr} is {short(r.seen)} on the "
                    f"{'server' if judge_server else 'client'}, the value in use is "
                    f"{short(r.expected)}")
            r.moved = [f"{self._who(mid)}.{a} {short(v)} -> {short(c.get(c.server, mid, a))}"
                       for (mid, a), v in before.items()
                       if a in ("value", "active") and (mid, a) != (model, attr)
                       and c.text(mid) not in RESULT_WIDGETS
                       and not same(c.get(c.server, mid, a), v)]
            if self.notice_id:
                visible = c.get(c.client, self.notice_id, "visible")
                r.notice = paragraphs(c.get(c.client, self.notice_id, "text")) if visible else []
                mine = [ev for ev in c.events[first_event:]
                        if ev.get("model", {}).get("id") == self.notice_id
                        and ev.get("attr") in ("text", "visible")]
                r.notice_fresh = bool(mine)
                r.notice_history = [paragraphs(ev["new"]) for ev in mine
                                    if ev["attr"] == "text"]
            return not r.in_use_problem() and not (needs_notice and r.notice_problem())

        try:
            r.answer, text = await c.patch(events, timeout=timeout, until=until, done=observe)
        except (TimeoutError, asyncio.TimeoutError, RuntimeError) as exc:
            r.answer, text = "none", ""
            r.note = f"{type(exc).__name__}: {exc}"
        if r.answer == "ERROR":
            r.error = str(json.loads(text).get("text", ""))[:200] if text.startswith("{") else ""
        observe()
        r.seconds = time.perf_counter() - t0
        self.results.append(r)
        t1 = time.perf_counter()
        await self.restore(r)
        r.restore_seconds = time.perf_counter() - t1
        r.log = c.log_since(offset)
        return r

    def _who(self, mid):
        return f"{kind_of(self.c.names[mid])} {self.c.text(mid)[:40]!r}"

    async def restore(self, r: Result | None = None) -> None:
        """Bring the server back to the baseline and the client's copy back to the server's:
        the preset in use when the state moved (the app then shows 'custom'), then the values
        still off, re-sent in one message, then (if still off) 'custom' and the preset again."""
        c = self.c
        off = lambda: [(k, v) for k, v in self.baseline.items()   # noqa: E731
                       if not same(c.get(c.server, *k), v)
                       and c.text(k[0]) not in RESULT_WIDGETS]
        preset = self.baseline.get((self.preset_id, "value"))
        quick = {"first_window": QUIET_WINDOW}     # a change the app takes: no notice expected
        if off() and preset is not None and not same(c.get(c.server, self.preset_id, "value"),
                                                     preset):
            await c.set(self.preset_id, "value", preset, **quick)
        if off():
            await c.patch([changed(m, a, v) for (m, a), v in off()], **quick)
        if off() and preset is not None:
            await c.set(self.preset_id, "value", "custom", **quick)
            await c.set(self.preset_id, "value", preset, **quick)
            if off():
                await c.patch([changed(m, a, v) for (m, a), v in off()], **quick)
        left = off()
        if left and r is not None:
            r.note = (r.note + "; " if r.note else "") + "could not restore " + ", ".join(
                f"{self._who(m)}.{a} (now {short(c.get(c.server, m, a))}, was {short(v)})"
                for (m, a), v in left)
            self.baseline = c.snapshot()        # go on from there
        for mid in c.server:
            for a in TRACKED:
                if a in c.server[mid] or a in c.client[mid]:
                    c.client[mid][a] = c.get(c.server, mid, a)

    # -- phases -------------------------------------------------------------------------------
    async def open_every_tab(self):
        """Open each tab once (its content is built then), then go back."""
        c, seen = self.c, set()
        while True:
            todo = [m for m in c.of_kind("tabs") if m not in seen]
            if not todo:
                break
            for mid in todo:
                seen.add(mid)
                active = c.get(c.server, mid, "active") or 0
                for i in range(len(c.get(c.server, mid, "tabs") or [])):
                    if i != active:
                        await c.set(mid, "active", i, timeout=120)
                await c.set(mid, "active", active, timeout=120)

    def find_notice_pane(self):
        c = self.c
        for mid, name in c.names.items():
            if name.endswith("markup.HTML") and any(
                    ".tm-notice" in str(s) for s in c.get(c.server, mid, "stylesheets") or []):
                self.notice_id = mid
        for mid in c.of_kind("select"):
            if c.text(mid) == "Preset":
                self.preset_id = mid

    async def value_cases(self):
        """Every (widget, bad value) of the table, round robin over the widgets."""
        c, queues = self.c, []
        for mid in c.of_kind(*BAD_VALUES):
            kind = kind_of(c.names[mid])
            q = []
            for attr, values in BAD_VALUES[kind].items():
                if attr not in c._props(mid):
                    continue
                for label, value in values:
                    if callable(value):
                        try:
                            value = value({a: decode(c.get(c.server, mid, a)) for a in TRACKED})
                        except (TypeError, KeyError):
                            continue
                    q.append((f"{kind}.{attr}={label}", attr, label, value))
            queues.append((mid, q))
            self.enumerated.setdefault(kind, []).append(c.text(mid) or mid)
        for i in range(max(len(q) for _, q in queues)):
            for mid, q in queues:
                if i < len(q):
                    row, attr, label, value = q[i]
                    cls = Model.model_class_reverse_map[c.names[mid]]
                    refused = bokeh_refuses(cls, attr, value)
                    on = CHECKED_ON.get(attr, attr)
                    await self.case(row, f"{self._who(mid)}.{attr}={label}", self.names(mid),
                                    attr not in NO_NOTICE_PROPS and not refused,
                                    [changed(mid, attr, value)], model=mid, attr=on,
                                    expected=self.baseline.get((mid, on)), judge_server=refused)

    async def disabled_cases(self):
        """Values on disabled sliders, as they are and after each checkbox is switched once."""
        c = self.c

        async def on_disabled(mids, how):
            for mid in mids:
                lo, hi = decode(c.get(c.server, mid, "start")), decode(c.get(c.server, mid, "end"))
                if lo is None or hi is None:      # a number box without bounds (a typed entry)
                    mid_value = 1.5
                else:
                    mid_value = float(f"{(lo + 0.37 * (hi - lo)):.3g}")
                await self.case("disabled: a value in range",
                                f"{self._who(mid)}.value={mid_value} ({how})", self.names(mid),
                                True, [changed(mid, "value", mid_value)], model=mid, attr="value")
                await self.case("disabled: disabled=false", f"{self._who(mid)}.disabled=false "
                                f"({how})", self.names(mid), False,
                                [changed(mid, "disabled", False)], model=mid, attr="disabled")
        sliders = c.of_kind("slider", "number input")
        await on_disabled([m for m in sliders if c.get(c.server, m, "disabled")], "disabled now")
        for box in c.of_kind("checkbox"):
            was = bool(c.get(c.server, box, "active"))
            disabled = {m for m in sliders if c.get(c.server, m, "disabled")}
            await c.set(box, "active", not was)
            self.baseline = c.snapshot()
            newly = [m for m in sliders if c.get(c.server, m, "disabled") and m not in disabled]
            await on_disabled(newly, f"after {c.text(box)!r} set to {not was}")
            await c.set(box, "active", was)
            self.baseline = c.snapshot()

    async def button_cases(self):
        """Click each button; one that disables itself while it works is clicked again then.
        The buttons that change the state (:data:`HISTORY_BUTTONS`: a click on an enabled one
        is a change of state, not a fault) are clicked only while disabled (or hidden): nothing
        may change, and a notice must name the button."""
        c = self.c
        for mid in c.of_kind("button"):
            if c.text(mid) in HISTORY_BUTTONS:
                if c.get(c.server, mid, "disabled") or (c.text(mid) == "Back to the figure"
                                                         and not c.get(c.server, mid, "visible")):
                    label = c.text(mid)
                    await self.case("button: click while disabled", f"button {label!r} clicked "
                                    "while disabled", [label], True,
                                    [bokeh_event("button_click", {"model": {"id": mid}})])
                continue
            if c.get(c.server, mid, "disabled"):
                continue
            first = len(c.events)
            t0 = time.perf_counter()
            await c.patch([bokeh_event("button_click", {"model": {"id": mid}})], timeout=120)
            if not any(e.get("model", {}).get("id") == mid and e.get("attr") == "disabled"
                       and e.get("new") is True for e in c.events[first:]):
                await c.settle()
                continue
            label = c.text(mid)
            if c.get(c.server, mid, "disabled"):
                r = await self.case("button: click while disabled", f"button {label!r} clicked "
                                    "while disabled", [label], True,
                                    [bokeh_event("button_click", {"model": {"id": mid}})],
                                    until=lambda: not c.get(c.server, mid, "disabled"),
                                    timeout=300)
            else:
                self.problems.append(f"{label!r} was done before it could be clicked again")
                continue
            elapsed = time.perf_counter() - t0
            # a second run would send the data again: watch as long again as the first took
            await c.settle(timeout=elapsed + 60, until=_after(1.5 * elapsed + 1.0))
            runs = _data_updates(c, c.events[first:])
            if runs > 1:
                r.value_problem = (f"the click while disabled started another run: the "
                                   f"figures' data was sent {runs} times")
            r.log = c.log_since(r.log_offset)
            r.note = (r.note + "; " if r.note else "") + f"first run {elapsed:.1f} s"
            for key in [k for k in self.baseline if c.text(k[0]) in RESULT_WIDGETS]:
                self.baseline[key] = self.initial[key] = c.get(c.server, *key)   # the run's

    async def tap_cases(self):
        c = self.c
        figs = [m for m, n in c.names.items()
                if issubclass(Model.model_class_reverse_map.get(n, Model), bm.Plot)
                and "tap" in _entries(c.get(c.server, m, "subscribed_events"))]
        self.enumerated["tap"] = [c.text(m) for m in figs]
        for label, coords in TAP_CASES:
            for mid in figs:
                await self.case(f"tap: {label}", f"tap on {c.text(mid)!r}: {label}",
                                ["map", c.text(mid)], True, [tap_event(mid, coords)])

    async def file_cases(self):
        c = self.c
        files = c.of_kind("file")
        self.enumerated["file"] = [c.text(m) or m for m in files]
        for mid in files:
            for case in FILE_CASES:
                label, filename, mime, value = case
                first = len(c.events)
                refused = _row_refused((None, "file", "value", label, case))
                r = await self.case(f"file: {label}", f"file input {c.text(mid)!r}: {label}",
                                    self.names(mid), not refused,
                                    [changed(mid, "mime_type", mime),
                                     changed(mid, "filename", filename),
                                     changed(mid, "value", value)])
                cleared = any(e.get("kind") == "MessageSent" and mid in json.dumps(e)
                              and "clear" in json.dumps(e).lower() for e in c.events[first:])
                if not cleared and not refused:
                    r.value_problem = "the input was not cleared (no clear_input event)"

    async def protocol_cases(self):
        c = self.c
        slider = c.of_kind("slider")[0]
        events = {
            "button_click on a slider": bokeh_event("button_click", {"model": {"id": slider}}),
            "tap on a slider": tap_event(slider, {"x": 0.0, "y": 0.0}),
            "unknown event name": bokeh_event("no_such_event", {"model": {"id": slider}}),
            "ModelChanged of an unknown model": changed("p999999999", "value", 1.0),
            "ModelChanged of an unknown property": changed(slider, "no_such_property", 1.0),
        }
        for label in PROTOCOL_CASES:
            await self.case(f"protocol: {label}", label, [], False, [events[label]])

    async def go(self):
        c = self.c
        self.phases = {}
        phases = [("open every tab", self.open_every_tab), ("values", self.value_cases),
                  ("disabled controls", self.disabled_cases), ("files", self.file_cases),
                  ("buttons", self.button_cases), ("taps", self.tap_cases),
                  ("protocol", self.protocol_cases)]
        await c.settle()
        for name, phase in phases:
            t0 = time.perf_counter()
            await phase()
            if name == "open every tab":
                self.find_notice_pane()
                self.baseline = c.snapshot()
                self.initial = dict(self.baseline)
            self.phases[name] = time.perf_counter() - t0
        await c._write("PULL-DOC-REQ", {})
        _, content = await c._expect("PULL-DOC-REPLY", 60)
        self.final_doc = json.loads(content)["doc"]


#: Buttons that change the state when enabled: the history's, the paper guide's, the pin's and
#: the Tolerances tab's "Load into Compare".
HISTORY_BUTTONS = ("Undo", "Redo", "Reset to defaults", "Reset to preset", "‹ Previous",
                   "Next ›", "Back to the figure", "Pin this run (A)", "Unpin",
                   "Load into Compare")


#: Widgets whose options and value a computation sets (the Tolerances tab's failing samples,
#: after "Compute tolerances"): a run moving them is its result, not a fault.
RESULT_WIDGETS = ("Failing samples (at this R0)",)


def _after(seconds: float):
    end = time.perf_counter() + seconds
    return lambda: time.perf_counter() >= end


def _entries(v):
    if isinstance(v, dict):
        return v.get("entries", [])
    return v or []


def _data_updates(c: Fuzzer, events) -> int:
    """How many times the images' data was sent (the sources of every Image glyph's renderer:
    one run of a map computation sends each once)."""
    images = {c.get(c.server, m, "data_source")["id"] for m, n in c.names.items()
              if n == "GlyphRenderer" and c.names.get(
                  (c.get(c.server, m, "glyph") or {}).get("id")) == "Image"}
    counts = {}
    for e in events:
        mid = e.get("model", {}).get("id") if isinstance(e.get("model"), dict) else None
        if mid in images and (e.get("kind") == "ColumnDataChanged" or e.get("attr") == "data"):
            counts[mid] = counts.get(mid, 0) + 1
    return max(counts.values(), default=0)


def control_labels() -> dict[str, str]:
    """Widget label (or radio labels joined by ' / ') -> the label its notices start with."""
    import panel as pn
    from twomass_app.controls import ControlsView
    from twomass_app.store import Store

    store = Store()
    out = {}
    for name, control in ControlsView(store).items.items():
        if isinstance(control, pn.widgets.Widget):       # a plain control: Widget.from_param
            widgets, label = [control], store.state.param[name].label
        else:
            widgets = [getattr(control, a) for a in ("widget", "auto", "off", "slider")
                       if hasattr(control, a)]
            label = control.label
        for w in widgets:
            if isinstance(w, (pn.widgets.RadioButtonGroup, pn.widgets.CheckButtonGroup)):
                out[" / ".join(w.labels)] = label
            else:
                out[w.label] = label
    # the machine's switch sits above the observers (compare_view), not in the controls
    from twomass_app.compare_view import MACHINE_OPTIONS
    out[" / ".join(MACHINE_OPTIONS)] = store.state.param["machine"].label
    return out


# -- fixtures and tests ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fuzz_server():
    """A server of its own: its log holds this file's cases only. ``TWOMASS_FUZZ_APP`` may name
    another app directory to serve (e.g. a copy of another checkout's ``app/``)."""
    with serve_panel(os.environ.get("TWOMASS_FUZZ_APP", "app/"), "app",
                     prefix="twomass_fuzz_") as served:
        yield served


@pytest.fixture(scope="module")
def fuzz(fuzz_server):
    base, log_path = fuzz_server
    labels = control_labels()

    async def go():
        c = Fuzzer(f"{base}/app", Path(log_path))
        await c.open()
        run = Run(c, labels)
        try:
            await run.go()
        finally:
            await c.close()
        return run
    t0 = time.perf_counter()
    run = _run(go())
    run.seconds = time.perf_counter() - t0
    report = Path(log_path).with_name("fuzz_report.txt")
    report.write_text(summary(run))
    print(f"\nfuzz: {len(run.results)} cases in {run.seconds:.1f} s; server log {log_path}; "
          f"every failing case: {report}", file=sys.stderr)
    return run


def summary(run) -> str:
    """Every failing case by check, with its log excerpt or what the client saw."""
    checks = [("log", Result.log_problem), ("value in use", Result.in_use_problem),
              ("notice", lambda r: r.notice_problem() if r.needs_notice else "")]
    out = [f"{len(run.results)} cases; phases (s): "
           + ", ".join(f"{k} {v:.1f}" for k, v in run.phases.items())]
    for name, check in checks:
        failing = [(r, check(r)) for r in run.results if check(r)]
        out.append(f"\n== {name}: {len(failing)} failing case(s)")
        out += [f"- {r.describe()}: {p}" for r, p in failing]
    return "\n".join(out) + "\n"


def _of(run, row) -> list[Result]:
    found = [r for r in run.results if r.row == row]
    assert found, f"no case of row {row!r}: the document has no such widget or event"
    return found


def _report(failing) -> str:
    return f"{len(failing)} case(s):\n" + "\n".join(f"- {r.describe()}: {p}" for r, p in failing)


ROW_IDS = [r[0] for r in ROWS]


@pytest.mark.parametrize("row", ROW_IDS)
def test_no_traceback(fuzz, row):
    failing = [(r, r.log_problem()) for r in _of(fuzz, row) if r.log_problem()]
    if failing:
        pytest.fail(_report(failing), pytrace=False)


@pytest.mark.parametrize("row", ROW_IDS)
def test_the_widget_is_back_on_the_value_in_use(fuzz, row):
    failing = [(r, r.in_use_problem()) for r in _of(fuzz, row) if r.in_use_problem()]
    if failing:
        pytest.fail(_report(failing), pytrace=False)


@pytest.mark.parametrize("row", [r[0] for r in ROWS if _needs_notice(r)])
def test_a_notice_names_the_control(fuzz, row):
    failing = [(r, r.notice_problem()) for r in _of(fuzz, row)
               if r.needs_notice and r.notice_problem()]
    if failing:
        pytest.fail(_report(failing), pytrace=False)


@pytest.mark.parametrize("row", [r[0] for r in ROWS if r[1] in REPRESENTATIVE])
def test_bokeh_refuses_exactly_the_values_of_the_wrong_type(fuzz, row):
    """An ERROR reply for the values Bokeh's validation refuses, OK for the others."""
    spec = next(r for r in ROWS if r[0] == row)
    want = "ERROR" if _row_refused(spec) else "OK"
    failing = [(r, f"reply {r.answer}, expected {want}") for r in _of(fuzz, row)
               if r.answer != want]
    if failing:
        pytest.fail(_report(failing), pytrace=False)


def test_every_input_widget_of_the_document_is_fuzzed(fuzz):
    c = fuzz.c
    unknown = [f"{c.names[m]} {c.text(m)!r}" for m in c.of_kind("unknown")]
    assert not unknown, f"input widgets of a kind the table does not know: {unknown}"
    for kind in ("slider", "number input", "checkbox", "radio", "check group", "select", "tabs",
                 "file", "tap"):
        assert fuzz.enumerated.get(kind), f"no {kind} in the document"
    assert fuzz.notice_id and fuzz.preset_id, "no notice pane or no Preset select"
    assert not fuzz.problems, fuzz.problems


def test_the_server_document_ends_on_the_values_in_use(fuzz):
    """After every case (and its undoing) a fresh pull holds the values the session began with."""
    doc = {m["id"]: m for m in _find(fuzz.final_doc, lambda m: "id" in m and "name" in m, [])}
    c = fuzz.c
    off = []
    for (mid, a), v in fuzz.initial.items():
        if mid not in doc:
            continue
        now = doc[mid].get("attributes", {}).get(a, c.get({}, mid, a))
        if not same(now, v):
            off.append(f"{fuzz._who(mid)}.{a}: {short(now)} (began {short(v)})")
    assert not off, off


def test_no_traceback_in_the_whole_server_log(fuzz, fuzz_server):
    log = Path(fuzz_server[1]).read_text(errors="replace")
    assert "Traceback" not in log, _excerpt(log, 3000)
