"""Once per server process, at start: which numba threading layer runs the parallel batches.

numba picks ``tbb``, then ``omp`` (needs libgomp), then ``workqueue``; ``workqueue`` is not
thread-safe, so :func:`twomass._kernel.run_batch` serializes batches (two sessions computing
maps then take turns). The Docker image installs libgomp1 so that it gets ``omp``. Which
layer is in use is known only after a parallel call: :func:`log_threading_layer` makes a tiny
one (2 short scenarios, kernels from numba's cache) and logs the answer on ``twomass.app``::

    INFO     numba threading layer: omp
    WARNING  numba threading layer workqueue is not thread-safe: ...   (only for workqueue)
"""
from __future__ import annotations

import logging
import threading

log = logging.getLogger("twomass.app")

#: the layer that is not thread-safe (batches are serialized under it)
UNSAFE_LAYER = "workqueue"

_lock = threading.Lock()
_layer: str | None = None          # set by the first call in this process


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
