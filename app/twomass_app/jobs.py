"""Heavy work off the server's event loop: one update at a time per page, maps queued per process.

One Tornado event loop serves every page of a process: a computation run on it stops every
other page until it ends. So in a server session:

- :func:`in_turns` builds a page in steps, one per turn of the loop.
- :class:`Latest` runs a page's updates (the Compare data, the Variants batch) on a small
  shared thread pool, one at a time per page; a request made while one runs waits, and a newer
  request replaces it (only the newest state is computed). The result is handed back to the
  page's event loop (``Document.add_next_tick_callback``), where the views show it.
- :data:`MAPS` (:class:`MapQueue`) runs robustness maps, which take seconds: at most
  :data:`MAX_RUNNING_MAPS` at a time per process (each already uses every core through numba),
  at most :data:`MAX_WAITING_MAPS` waiting (first come, first served; each page is told its
  place), and a map whose page has closed is dropped from the queue or stopped after its
  current chunk.

The kernels release the GIL (numba ``nogil``) and the parallel batches started here use one
core fewer than the machine has, so the event loop keeps answering while they run. Their threads
also run at a lower CPU priority than the event loops (:data:`UPDATE_NICE`, :data:`MAP_NICE`):
on a server whose cores are all busy (two processes, each computing a map), the scheduler still
gives the loops the CPU whenever a page needs it, and the maps take what is left. Without a
document (tests, scripts, a notebook) everything runs at once, in the caller.
"""
from __future__ import annotations

import logging
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable

log = logging.getLogger("twomass.app")

#: Threads computing page updates, shared by every page of the process (one update per page).
UPDATE_THREADS = 2
#: Robustness maps computed at once per process (each one uses all cores).
MAX_RUNNING_MAPS = 1
#: Maps that may wait for their turn per process; beyond that a click is refused.
MAX_WAITING_MAPS = 6

#: Nice steps of the update threads below the process (a heavy update of one page yields the
#: CPU to the event loop, which serves every page: CFS weights 1024 vs 110, the loop gets ~90 %).
UPDATE_NICE = 10
#: Nice steps of the map threads below the process (19 is the lowest priority: a map takes
#: only the CPU that no page and no update wants).
MAP_NICE = 19

_UPDATES = ThreadPoolExecutor(UPDATE_THREADS, thread_name_prefix="twomass-update")
_MAP_THREADS = ThreadPoolExecutor(MAX_RUNNING_MAPS, thread_name_prefix="twomass-map")


def _lower_priority(steps: int) -> None:
    """Make the calling thread ``steps`` nicer than the process (at most 19; once per thread).

    Linux schedules threads, and ``setpriority(PRIO_PROCESS, tid)`` sets one thread's nice
    value; lowering one's own priority needs no privilege. Elsewhere this does nothing.
    """
    if not hasattr(os, "setpriority") or not hasattr(threading, "get_native_id"):
        return
    try:
        tid = threading.get_native_id()
        target = min(19, os.getpriority(os.PRIO_PROCESS, os.getpid()) + steps)
        if os.getpriority(os.PRIO_PROCESS, tid) < target:
            os.setpriority(os.PRIO_PROCESS, tid, target)
    except OSError as exc:     # e.g. a sandbox that forbids it: the work still runs
        log.info("could not lower a worker thread's priority (%s)", exc)


def _background(work, nice: int):
    """``work`` run ``nice`` steps below the event loop's priority, with one numba thread fewer
    than the cores (at least one): the parallel batches of a page (Variants, maps) then leave a
    core to the event loop, which answers every other page meanwhile.
    ``numba.set_num_threads`` is per calling thread, as the nice value is (on Linux); with one
    numba thread the batch runs on the calling thread itself (OpenMP's master thread)."""
    def run(*args, **kwargs):
        import numba

        _lower_priority(nice)
        numba.set_num_threads(max(1, numba.config.NUMBA_NUM_THREADS - 1))
        return work(*args, **kwargs)
    return run


def _loop():
    """The event loop of the calling thread (a server session's), or None."""
    from tornado.ioloop import IOLoop

    try:
        return IOLoop.current(instance=False)
    except RuntimeError:
        return None


def _on_loop(loop, doc, fn, *args) -> None:
    """Call ``fn(*args)`` as a callback of the document, from any thread.

    ``IOLoop.add_callback`` is the one thread-safe way onto the loop; there the document's own
    next-tick callback takes its lock (Bokeh sends the model changes it makes). While a
    connected browser draws the page, the call waits until it has (:func:`in_turns`).
    """
    def deliver():
        if _drawing(doc):        # shown once the browser has drawn the page (see in_turns)
            _after_drawn(doc, deliver)
        else:
            fn(*args)

    loop.add_callback(lambda: _next_tick(doc, deliver, "its result arrived"))


def _at_once(work, done) -> None:
    try:
        result = work()
    except Exception as exc:  # noqa: BLE001 - handed to done, as in a server session
        done(None, exc)
    else:
        done(result, None)


class Latest:
    """Run a page's computations one at a time off the event loop; only the newest waits.

    Parameters
    ----------
    doc : bokeh.document.Document or None
        The page. ``None``: :meth:`submit` runs the work at once in the caller.
    loop : tornado.ioloop.IOLoop, optional
        The page's event loop (default: the loop :meth:`submit` is first called on).
    """

    def __init__(self, doc=None, loop=None):
        self.doc = doc
        self.loop = loop          # the page's event loop: taken at the first submit (on it)
        self._busy = False
        self._next: tuple | None = None
        self._closed = False

    @property
    def busy(self) -> bool:
        """A computation of this page is running (its result not yet shown)."""
        return self._busy

    def submit(self, work: Callable[[], object], done: Callable[[object, BaseException | None], None]) -> None:
        """Compute ``work()`` and call ``done(result, error)`` on the page's event loop.

        Called on the event loop. If a computation of this page is running, this one waits for
        it and replaces any other that was waiting (whose ``done`` is never called).
        """
        if self.doc is None:
            _at_once(work, done)
            return
        if self._closed:
            return
        if self._busy:
            self._next = (work, done)
            return
        self.loop = self.loop or _loop()
        if self.loop is None:         # not called on an event loop after all: at once, here
            _at_once(work, done)
            return
        self._start(work, done)

    def close(self) -> None:
        """The page has closed: drop what waits (a running computation ends unseen)."""
        self._closed, self._next = True, None

    def _start(self, work, done) -> None:
        self._busy = True
        future = _UPDATES.submit(_background(work, UPDATE_NICE))
        future.add_done_callback(lambda f: _on_loop(self.loop, self.doc, self._finish, f, done))

    def _finish(self, future, done) -> None:
        self._busy = False
        if self._closed:
            return
        waiting, self._next = self._next, None
        if waiting is not None:           # the state moved on: compute the newest one instead
            self._start(*waiting)
            return
        error = future.exception()
        done(None if error else future.result(), error)


def in_turns(doc, steps) -> None:
    """Run ``steps`` one per turn of the page's event loop, in order (at once without a session).

    Building a page holds its process's event loop (Bokeh model construction: ~0.25 s for the
    dashboard's first document), and every other page of the process waits meanwhile. In
    turns, a change another page sends is handled between two steps; the page's address
    (``GET``) is answered before the first step, so the browser loads its scripts while the
    server builds.

    Once a browser is connected and until it says it has drawn the page (``document_ready``),
    the steps wait: it can pull the page at any moment, and Panel 1.9.4 drops the layout changes
    made in that interval (a Panel layout holds its model updates with ``pn.io.hold``, which
    discards what it held on a page not yet ready, expecting the page to be pulled later). A
    browser that pulled a half-built page then never got its controls
    (``tests/test_app_late_connection.py``).

    Parameters
    ----------
    doc : bokeh.document.Document or None
        The page. Without a server session the steps run here, at once.
    steps : iterable of callable
        Each ``step()`` runs in its own callback of the document (its lock held, its changes
        sent in one message). A page that closes before its turn drops the rest.
    """
    steps = list(steps)
    if doc is None or doc.session_context is None:
        for step in steps:
            step()
        return

    def turn():
        if _drawing(doc):
            _after_drawn(doc, turn)
            return
        step = steps.pop(0)
        # the step's changes in one message: Bokeh's own hold (a next-tick callback holds the
        # document's lock, which its unhold needs); Panel's drops what it held on a page whose
        # browser has not said document_ready, and with it the page's "built" mark
        held = doc.callbacks.hold_value is None
        if held:
            doc.hold("combine")
        try:
            step()
        finally:
            if held:
                doc.unhold()
            if steps:
                _next_turn()

    def _next_turn():
        if not _next_tick(doc, turn, "it was built"):
            steps.clear()

    if steps:
        _next_turn()


def _drawing(doc) -> bool:
    """A browser is connected to the page and has not yet said it has drawn it
    (``document_ready``): Panel drops the layout changes made meanwhile (:func:`in_turns`)."""
    import panel as pn
    from panel.io.state import set_curdoc

    context = getattr(doc, "session_context", None)
    session = getattr(context, "session", None)
    if session is None or not session.connection_count:
        return False
    with set_curdoc(doc):
        return not pn.state.loaded


def _after_drawn(doc, callback) -> None:
    """Run ``callback`` in a callback of the document once the browser has drawn the page."""
    import panel as pn
    from panel.io.state import set_curdoc

    with set_curdoc(doc):
        pn.state.onload(lambda: _next_tick(doc, callback, "it was drawn"))


def _next_tick(doc, callback, before: str) -> bool:
    """``doc.add_next_tick_callback(callback)`` (the one Document method safe from any
    thread); False, logged as "page closed before <before>", if the page has closed."""
    try:
        doc.add_next_tick_callback(callback)
    except Exception as exc:  # noqa: BLE001 - a destroyed document refuses callbacks
        log.info("page closed before %s (%s)", before, type(exc).__name__)
        return False
    return True


class Busy(RuntimeError):
    """The process's map queue is full."""


class Cancelled(Exception):
    """A map stopped because its page closed (raised from its progress callback)."""


class MapJob:
    """One page's map: ``work(progress)`` with what the page is told, each on its event loop.

    Parameters
    ----------
    doc : bokeh.document.Document or None
    work : callable
        ``work(progress=...) -> result``; ``progress(fraction)`` is called between chunks.
    place : callable
        ``place(n)``: n maps run or wait before this one (0: computing now).
    progress : callable
        ``progress(fraction)``.
    done : callable
        ``done(result, error)``; ``error`` is an exception or None.
    loop : tornado.ioloop.IOLoop, optional
        The page's event loop (default: the caller's).
    """

    def __init__(self, doc, work, place, progress, done, loop=None):
        self.doc, self.work = doc, work
        self.loop = loop or (_loop() if doc is not None else None)
        self._place, self._progress, self._done = place, progress, done
        self.cancelled = False

    def tell(self, fn, *args) -> None:
        if self.cancelled:
            return
        if self.doc is None:
            fn(*args)
        elif self.loop is None:       # made off the event loop: the document queues it
            self.doc.add_next_tick_callback(lambda: fn(*args))
        else:
            _on_loop(self.loop, self.doc, fn, *args)

    def progress(self, fraction: float) -> None:
        """From the worker thread, between chunks: report, or stop if the page has closed."""
        if self.cancelled:
            raise Cancelled()
        self.tell(self._progress, fraction)

    def run(self) -> None:
        try:
            result = self.work(progress=self.progress)
        except Cancelled:
            log.info("map stopped: its page closed")
            return
        except Exception as exc:  # noqa: BLE001 - reported to the page (a ValueError says why)
            if not isinstance(exc, ValueError):
                log.error("map failed", exc_info=exc)
            self.tell(self._done, None, exc)
            return
        self.tell(self._done, result, None)


class MapQueue:
    """Robustness maps of every page of a process: a few run, a few wait, the rest are refused.

    Parameters
    ----------
    running : int
        Maps computed at once.
    waiting : int
        Maps that may wait; :meth:`submit` raises :class:`Busy` beyond that.
    executor : concurrent.futures.Executor, optional
        Where maps run (``running`` threads).
    """

    def __init__(self, running: int = MAX_RUNNING_MAPS, waiting: int = MAX_WAITING_MAPS,
                 executor=None):
        self.running_max, self.waiting_max = running, waiting
        self._executor = executor or _MAP_THREADS
        self._lock = threading.Lock()
        self._running: list[MapJob] = []
        self._waiting: list[MapJob] = []

    def submit(self, job: MapJob) -> int:
        """Queue a map; returns how many run or wait before it (0: it starts now).

        Raises
        ------
        Busy
            When :attr:`waiting_max` maps already wait.
        """
        with self._lock:
            if len(self._running) < self.running_max:
                self._running.append(job)
                start = True
            elif len(self._waiting) < self.waiting_max:
                self._waiting.append(job)
                start = False
            else:
                raise Busy(f"{len(self._running) + len(self._waiting)} maps are being computed "
                           "or waiting on this server")
            place = 0 if start else len(self._running) + len(self._waiting) - 1
        if start:
            self._start(job)
        else:
            job.tell(job._place, place)
        return place

    def cancel(self, job: MapJob) -> None:
        """Drop a waiting map, or stop a running one after its current chunk."""
        job.cancelled = True
        with self._lock:
            if job in self._waiting:
                self._waiting.remove(job)
                moved = True
            else:
                moved = False
        if moved:
            log.info("map left the queue: its page closed")
            self._tell_places()

    @property
    def counts(self) -> tuple[int, int]:
        """(running, waiting) maps now."""
        with self._lock:
            return len(self._running), len(self._waiting)

    def _start(self, job: MapJob) -> None:
        job.tell(job._place, 0)
        self._executor.submit(_background(self._run, MAP_NICE), job)

    def _run(self, job: MapJob) -> None:
        try:
            job.run()
        finally:
            with self._lock:
                self._running.remove(job)
                nxt = self._waiting.pop(0) if self._waiting else None
                if nxt is not None:
                    self._running.append(nxt)
            if nxt is not None:
                self._start(nxt)
            self._tell_places()

    def _tell_places(self) -> None:
        with self._lock:
            ahead = len(self._running)
            places = [(job, ahead + k) for k, job in enumerate(self._waiting)]
        for job, n in places:
            job.tell(job._place, n)


#: The process's map queue.
MAPS = MapQueue()
