"""Work off the event loop (app/twomass_app/jobs.py), with a stand-in document.

The stand-in records the callbacks handed to the "event loop" and runs them when the test says,
so the order of events is the test's, not the scheduler's; worker threads are real.
"""
from __future__ import annotations

import os
import sys
import threading
from types import SimpleNamespace
from concurrent.futures import ThreadPoolExecutor

import pytest
from bokeh.document import Document

from twomass_app.jobs import MAP_NICE, UPDATE_NICE, Busy, Latest, MapJob, MapQueue, in_turns


class Loop:
    """A document whose next-tick callbacks wait in a list until :meth:`run` (the loop thread)."""

    def __init__(self):
        self.calls, self.lock = [], threading.Condition()
        self.closed = False

    def add_callback(self, fn):       # the IOLoop's thread-safe entry: straight to the document
        fn()

    def add_next_tick_callback(self, fn):
        if self.closed:
            raise RuntimeError("document destroyed")
        with self.lock:
            self.calls.append(fn)
            self.lock.notify_all()

    def run(self, timeout=10.0):
        """Run callbacks (waiting up to ``timeout`` for the first one); returns how many ran."""
        with self.lock:
            self.lock.wait_for(lambda: self.calls, timeout)
        n = 0
        while True:
            with self.lock:
                if not self.calls:
                    return n
                fn = self.calls.pop(0)
            fn()
            n += 1


def test_latest_runs_work_on_a_worker_thread_and_reports_on_the_loop():
    loop, seen = Loop(), []
    jobs = Latest(loop, loop)
    jobs.submit(lambda: threading.current_thread().name, lambda r, e: seen.append((r, e)))
    assert jobs.busy
    loop.run()
    assert not jobs.busy
    assert len(seen) == 1 and seen[0][1] is None
    assert seen[0][0].startswith("twomass-update")     # not the test's (the loop's) thread


def test_latest_computes_only_the_newest_of_the_requests_made_while_one_runs():
    loop, seen, gate = Loop(), [], threading.Event()
    jobs = Latest(loop, loop)
    jobs.submit(lambda: gate.wait(10) and "first", lambda r, e: seen.append(r))
    for k in range(5):               # five more while the first runs: only the last is computed
        jobs.submit(lambda k=k: f"request {k}", lambda r, e: seen.append(r))
    gate.set()
    while jobs.busy:
        loop.run()
    # the first result is stale when it arrives (a newer request waits): never shown
    assert seen == ["request 4"]


def test_latest_hands_an_exception_to_done_and_keeps_working():
    loop, seen = Loop(), []
    jobs = Latest(loop, loop)
    jobs.submit(lambda: 1 / 0, lambda r, e: seen.append(type(e)))
    loop.run()
    jobs.submit(lambda: 2, lambda r, e: seen.append(r))
    loop.run()
    assert seen == [ZeroDivisionError, 2]


def test_latest_after_close_shows_nothing():
    loop, seen, gate = Loop(), [], threading.Event()
    jobs = Latest(loop, loop)
    jobs.submit(lambda: gate.wait(10), lambda r, e: seen.append("first"))
    jobs.submit(lambda: 1, lambda r, e: seen.append("second"))
    jobs.close()
    gate.set()
    loop.run()
    jobs.submit(lambda: 3, lambda r, e: seen.append("third"))
    assert seen == [] and loop.calls == []


def test_latest_without_a_document_runs_at_once():
    seen = []
    Latest(None).submit(lambda: threading.current_thread(), lambda r, e: seen.append(r))
    assert seen == [threading.current_thread()]


def _map(loop, log, gate=None, steps=3):
    """A MapJob whose work waits for ``gate`` and reports ``steps`` progress calls."""
    def work(*, progress):           # as twomass.robustness_map takes it
        for k in range(steps):
            if gate is not None:
                gate.wait(10)
            progress((k + 1) / steps)
        return "map"

    return MapJob(loop, work, lambda n: log.append(("place", n)),
                  lambda f: log.append(("progress", round(f, 2))),
                  lambda r, e: log.append(("done", r, e)), loop=loop)


def test_map_queue_runs_one_map_tells_the_others_their_place_and_refuses_beyond():
    loop, gate = Loop(), threading.Event()
    queue = MapQueue(running=1, waiting=2, executor=ThreadPoolExecutor(1))
    logs = [[], [], []]
    jobs = [_map(loop, logs[k], gate) for k in range(3)]
    assert [queue.submit(j) for j in jobs] == [0, 1, 2]   # maps before each one
    with pytest.raises(Busy, match="3 maps"):
        queue.submit(_map(loop, []))
    assert queue.counts == (1, 2)
    gate.set()
    while queue.counts != (0, 0):
        loop.run(0.05)
    loop.run(0.05)
    assert logs[0] == [("place", 0), ("progress", 0.33), ("progress", 0.67), ("progress", 1.0),
                       ("done", "map", None)]
    # each is told how many maps are before it, and again whenever that changes
    assert [x[1] for x in logs[1] if x[0] == "place"] == [1, 0]
    assert [x[1] for x in logs[2] if x[0] == "place"] == [2, 1, 0]
    assert logs[1][-1] == logs[2][-1] == ("done", "map", None)


def test_map_queue_drops_a_waiting_map_whose_page_closed_and_moves_the_rest_up():
    loop, gate = Loop(), threading.Event()
    queue = MapQueue(running=1, waiting=3, executor=ThreadPoolExecutor(1))
    logs = [[], [], []]
    jobs = [_map(loop, logs[k], gate) for k in range(3)]
    for j in jobs:
        queue.submit(j)
    queue.cancel(jobs[1])
    assert queue.counts == (1, 1)
    loop.run(0.05)
    assert [x[1] for x in logs[2] if x[0] == "place"] == [2, 1]   # was 2 behind; now 1
    gate.set()
    while queue.counts != (0, 0):
        loop.run(0.05)
    loop.run(0.05)
    assert not any(x[0] == "done" for x in logs[1])  # never ran, never told
    assert ("done", "map", None) in logs[2]


def test_map_queue_stops_a_running_map_whose_page_closed_after_its_chunk():
    loop, gate, log = Loop(), threading.Event(), []
    queue = MapQueue(running=1, waiting=1, executor=ThreadPoolExecutor(1))
    job = _map(loop, log, gate, steps=100)
    queue.submit(job)
    queue.cancel(job)
    gate.set()
    while queue.counts != (0, 0):
        loop.run(0.05)
    loop.run(0.05)
    assert not any(x[0] in ("done", "progress") for x in log)


def test_map_error_reaches_the_page():
    loop, log = Loop(), []
    queue = MapQueue(running=1, waiting=0, executor=ThreadPoolExecutor(1))

    def work(*, progress):
        raise ValueError("no design")

    queue.submit(MapJob(loop, work, lambda n: None, lambda f: None,
                        lambda r, e: log.append((r, str(e))), loop=loop))
    while queue.counts != (0, 0):
        loop.run(0.05)
    loop.run(0.05)
    assert log == [(None, "no design")]


def _nice():
    """The calling thread's nice value (Linux: each thread has its own)."""
    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice is Linux's")
def test_page_updates_run_below_the_event_loops_priority():
    # The event loop (this thread) answers every page of the process; a heavy update of one
    # page must yield the CPU to it: its thread runs UPDATE_NICE steps nicer (at most 19).
    loop, seen = Loop(), []
    Latest(loop, loop).submit(_nice, lambda r, e: seen.append(r))
    loop.run()
    assert seen == [min(19, _nice() + UPDATE_NICE)]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="per-thread nice is Linux's")
def test_maps_run_below_page_updates():
    # A map (seconds to minutes of work) yields the CPU to every page, and to their updates.
    loop, log = Loop(), []
    queue = MapQueue(running=1, waiting=0, executor=ThreadPoolExecutor(1))
    queue.submit(MapJob(loop, lambda *, progress: _nice(), lambda n: None, lambda f: None,
                        lambda r, e: log.append(r), loop=loop))
    while queue.counts != (0, 0):
        loop.run(0.05)
    loop.run(0.05)
    assert log == [min(19, _nice() + MAP_NICE)]
    assert MAP_NICE > UPDATE_NICE > 0


class _SessionDoc(Document):
    """A document that says it belongs to a server session (``connections`` browsers connected
    to it); its next-tick callbacks wait in :attr:`calls` (the loop's turns are the test's)."""

    def __init__(self, connections: int = 0):
        super().__init__()
        self.calls, self.closed = [], False
        self.context = SimpleNamespace(session=SimpleNamespace(connection_count=connections))

    @property
    def session_context(self):
        return self.context

    def add_next_tick_callback(self, callback):
        if self.closed:
            raise RuntimeError("document destroyed")
        self.calls.append(callback)


def test_in_turns_runs_one_step_per_turn_of_the_loop_in_order():
    doc, ran = _SessionDoc(), []
    in_turns(doc, [lambda k=k: ran.append(k) for k in range(3)])
    assert ran == []                      # nothing before the loop's next turn
    for k in range(3):
        fn = doc.calls.pop(0)
        assert not doc.calls              # the next step is scheduled only after this one
        fn()
        assert ran == list(range(k + 1))
    assert not doc.calls


def test_in_turns_waits_while_a_connected_browser_draws_the_page(monkeypatch):
    """A browser connected and the page not yet drawn (no ``document_ready``): the next step
    waits for Panel's onload (Panel would drop its layout changes meanwhile); then the steps go
    on, a turn each. On the old code the step ran at once."""
    import panel as pn

    loaded = []
    monkeypatch.setattr(pn.state, "onload", lambda callback, threaded=False: loaded.append(
        callback))
    doc, ran = _SessionDoc(connections=1), []
    in_turns(doc, [lambda k=k: ran.append(k) for k in range(2)])
    doc.calls.pop(0)()
    assert ran == [] and doc.calls == [] and len(loaded) == 1
    monkeypatch.setattr(type(pn.state), "loaded", property(lambda self: True))
    loaded[0]()                           # document_ready: a turn is scheduled
    for k in range(2):
        doc.calls.pop(0)()
        assert ran == list(range(k + 1))
    assert doc.calls == [] and len(loaded) == 1


def test_in_turns_without_a_session_runs_every_step_at_once():
    ran = []
    in_turns(None, [lambda k=k: ran.append(k) for k in range(3)])
    assert ran == [0, 1, 2]


def test_in_turns_goes_on_after_a_failing_step_and_stops_when_the_page_closes():
    doc, ran = _SessionDoc(), []

    def fail():
        raise RuntimeError("a defect")

    in_turns(doc, [fail, lambda: ran.append(1), lambda: ran.append(2)])
    with pytest.raises(RuntimeError):
        doc.calls.pop(0)()
    step = doc.calls.pop(0)               # the next step still comes ...
    doc.closed = True                     # ... the page closes meanwhile: it runs, and the
    step()                                # last one is dropped (the document refuses it)
    assert ran == [1] and doc.calls == []
