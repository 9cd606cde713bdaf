"""Once per server process, at start: the garbage collector, and the numba threading layer.

**Garbage collection.** A full collection traverses every container object of the process
and holds its event loop meanwhile. What the process imported at start (numba, SciPy, Bokeh,
Panel, ... ~310,000 objects) is most of them, and never garbage: a full collection took
~0.2 s with one page open and 0.3-0.7 s with fifteen, and one 60 s class run on two processes
had 38 of them (benchmarks/RESULTS.md).
:func:`freeze_startup_heap` moves the start's objects out of the collector's sight
(``gc.freeze``) and lets more allocations pass between young collections
(:data:`GC_THRESHOLDS`), so short-lived cycles die young. Python's own full collections are
then off: each page built pushes its ~21,000 objects into the old generation, and Python
collected it in full every few page builds.
:data:`COLLECTOR` runs them instead, on the event loop, at most one per :data:`FULL_EVERY_S`:
when sessions have ended (a closed page is garbage in cycles; Panel's own collection after
them is cancelled) or objects reached the old generation.

**Threading layer.**

numba picks ``tbb``, then ``omp`` (needs libgomp), then ``workqueue``; ``workqueue`` is not
thread-safe, so :func:`twomass._kernel.run_batch` serializes batches (two sessions computing
maps then take turns). The Docker image installs libgomp1 so that it gets ``omp``. Which
layer is in use is known only after a parallel call: :func:`log_threading_layer` makes a tiny
one (2 short scenarios, kernels from numba's cache) and logs the answer on ``twomass.app``::

    INFO     numba threading layer: omp
    WARNING  numba threading layer workqueue is not thread-safe: ...   (only for workqueue)
"""
from __future__ import annotations

import gc
import importlib
import logging
import math
import threading
import time

from .compat import drop_panels_collection

log = logging.getLogger("twomass.app")

#: the layer that is not thread-safe (batches are serialized under it)
UNSAFE_LAYER = "workqueue"

_lock = threading.Lock()
_layer: str | None = None          # set by the first call in this process


#: ``gc.set_threshold`` after the start is frozen: allocations between two young collections
#: (Python's default 700), young collections per middle one, and (never: :data:`COLLECTOR`
#: runs the full ones) middle ones per full one.
GC_THRESHOLDS = (50_000, 20, 2**31 - 1)
#: Seconds between two full collections of a process, at least (each held the event loop
#: 0.2-0.7 s in the class benchmark, the start frozen).
FULL_EVERY_S = 120.0
#: Pages of ended sessions that may wait for the next collection (each holds a few MB): a
#: class reloading its pages gets a collection per this many, not one per 120 s.
DEAD_PAGES_MAX = 10
#: Modules a page imports only when it first needs them; imported before the freeze so that
#: their objects are frozen with the rest of the start.
LATE_IMPORTS = ("control", "twomass_app.theory", "twomass_app.robustness_view",
                "twomass_app.exports")

_frozen = False


def freeze_startup_heap(loop=None) -> int:
    """Freeze the process's objects of the start, once per process (later calls do nothing).

    Call before the first page is built (``app/main.py``): what is frozen is never collected.
    Python's own full collections are off from then on; with ``loop`` (the server's event
    loop) :data:`COLLECTOR` runs them.

    Returns
    -------
    int
        Objects frozen (0 on later calls).
    """
    global _frozen
    with _lock:
        if _frozen:
            return 0
        for name in LATE_IMPORTS:
            try:
                importlib.import_module(name)
            except ImportError as exc:      # never keep the server from starting
                log.warning("could not import %s before the freeze: %s", name, exc)
        gc.collect()
        gc.freeze()
        gc.set_threshold(*GC_THRESHOLDS)
        if loop is not None:
            COLLECTOR.start(loop)
        _frozen = True
        n = gc.get_freeze_count()
        log.info("garbage collector: %d objects of the start frozen; thresholds %s", n,
                 GC_THRESHOLDS)
        return n


class Collector:
    """The process's full garbage collections, on its event loop: one per
    :data:`FULL_EVERY_S` at most, when objects reached the old generation since the last.

    Pages of ended sessions are garbage in cycles: they are collected with the next full
    collection due, or at once when :data:`DEAD_PAGES_MAX` of them wait, and the freed heap
    is handed back to the OS after it. (Panel would collect in full ~5 s after every burst of
    ended sessions: :func:`.compat.drop_panels_collection` cancels that; any full collection
    counts as this one's last.)

    Parameters
    ----------
    clock : callable, optional
        Seconds (monotonic); for tests.
    """

    def __init__(self, clock=time.monotonic):
        self.clock = clock
        self.last = -math.inf      # when the last full collection (anyone's) ended
        self.loop = None
        self.trim_wanted = False
        self.ended = 0             # sessions ended since the last full collection
        self.live = 0              # sessions whose pages are open
        self._timer = None         # (handle, when) of the collection due for them

    def start(self, loop) -> None:
        """Follow every full collection and collect every :data:`FULL_EVERY_S` if needed;
        once per process."""
        if self.loop is None:
            self.loop = loop
            gc.callbacks.append(self.observe)
            loop.call_later(FULL_EVERY_S, self.tick)

    def session_started(self) -> None:
        """A page opened (its session's document is being built)."""
        self.live += 1

    def sessions_ended(self, loop) -> None:
        """A page closed: collect it with the next full collection allowed (pages that close
        before it share it); at once when :data:`DEAD_PAGES_MAX` pages wait, or when no page
        is open any more (a collection then holds up nobody). The heap goes back to the OS
        after it."""
        self.trim_wanted = True
        self.ended += 1
        self.live = max(0, self.live - 1)
        loop.add_callback(drop_panels_collection)   # after Panel scheduled it (next turn)
        now = self.clock()
        at = now if self.ended >= DEAD_PAGES_MAX or self.live == 0 else \
            max(now, self.last + FULL_EVERY_S)
        if self._timer is not None:
            if self._timer[1] <= at:     # one is due as soon: it collects these pages too
                return
            loop.remove_timeout(self._timer[0])
        self._timer = (loop.call_later(at - now, self._due), at)

    def _due(self) -> None:
        self._timer = None
        gc.collect()                     # (observe() notes it and hands the heap back)

    def observe(self, phase: str, info: dict) -> None:
        """``gc.callbacks`` entry (on whichever thread collects)."""
        if phase == "stop" and info.get("generation") == 2:
            self.last, self.ended = self.clock(), 0
            if self.trim_wanted and self.loop is not None:
                self.trim_wanted = False
                self.loop.add_callback(_trim)      # (thread-safe)

    def tick(self) -> None:
        """Collect if none ran for :data:`FULL_EVERY_S` and objects were promoted since."""
        if self.clock() - self.last >= FULL_EVERY_S and gc.get_count()[2] > 0:
            gc.collect()
        if self.loop is not None:
            self.loop.call_later(FULL_EVERY_S, self.tick)


def _trim() -> None:
    import ctypes

    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)   # hand freed heap back to the OS (glibc)
    except (OSError, AttributeError):  # not glibc
        pass


#: The process's collector (:func:`freeze_startup_heap` starts it).
COLLECTOR = Collector()


def log_threading_layer() -> str:
    """Log the numba threading layer once per process (later calls only return it).

    Returns
    -------
    str
        ``"tbb"``, ``"omp"``, ``"workqueue"``, or ``"unknown"`` when the parallel call failed
        (then a WARNING says why).
    """
    global _layer
    with _lock:
        if _layer is not None:
            return _layer
        try:
            import numba

            import twomass as tm

            short = tm.Scenario(t_end=2.0, disturbance_time=1.0)
            tm.simulate_batch([short, short.replace(observer="slow")])   # a parallel=True call
            layer = str(numba.threading_layer())
        except Exception as exc:   # never keep the server from starting
            layer = "unknown"
            log.warning("numba threading layer: unknown (the parallel call failed: %s)", exc)
        else:
            log.info("numba threading layer: %s", layer)
            if layer == UNSAFE_LAYER:
                log.warning("numba threading layer %s is not thread-safe: parallel batches "
                            "are serialized, one at a time per process (two sessions computing "
                            "maps take turns); install libgomp1 (apt) or tbb (pip) for a "
                            "thread-safe layer", layer)
        _layer = layer
        return layer


def _closed_socket(exc) -> bool:
    """The error of a write to a websocket its browser has already closed."""
    from tornado.iostream import StreamClosedError
    from tornado.websocket import WebSocketClosedError

    return isinstance(exc, (WebSocketClosedError, StreamClosedError))


def quiet_closed_websockets(loop) -> None:
    """A page closed while the server was still sending it an update (a student shutting a
    laptop, a tab closed mid-update): one log line instead of Panel's unretrieved task's two
    tracebacks. Any other unhandled task exception goes to the loop's previous handler.

    Parameters
    ----------
    loop : asyncio.AbstractEventLoop
        The server's loop (``IOLoop.current().asyncio_loop``).
    """
    previous = loop.get_exception_handler()

    def handler(lp, context):
        if _closed_socket(context.get("exception")):
            log.info("a page closed while an update was sent to it; the update was dropped")
            return
        if previous is not None:
            previous(lp, context)
        else:
            lp.default_exception_handler(context)

    loop.set_exception_handler(handler)
