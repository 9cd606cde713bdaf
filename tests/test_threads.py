"""The parallel kernel called from several threads at once (two sessions computing maps).

numba's ``workqueue`` threading layer (what a plain pip install gets without TBB or libgomp, as
in a slim Docker image) aborts the whole process when two threads enter a ``parallel=True``
function at the same time ("Concurrent access has been detected", exit 134). The batch entry
points serialize their calls, so every layer is safe.
"""
import os
import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent("""
    import threading
    import numba
    import twomass as tm

    errors = []
    def work(k):
        try:
            if k % 2:
                tm.robustness_map(tm.Scenario(), n_ratio=6, n_error=6)
            else:
                tm.simulate_batch([tm.Scenario(err_JL=e / 20) for e in range(-8, 9)])
        except Exception as exc:
            errors.append(repr(exc))
    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for t in threads: t.start()
    for t in threads: t.join()
    print("layer", numba.threading_layer(), "errors", errors)
""")


@pytest.mark.parametrize("layer", ["workqueue", "default"])
def test_concurrent_batches_do_not_abort_the_process(layer):
    env = dict(os.environ)
    if layer != "default":
        env["NUMBA_THREADING_LAYER"] = layer
    r = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, (r.returncode, r.stderr[-2000:])
    assert "errors []" in r.stdout, r.stdout
    if layer != "default":
        assert f"layer {layer}" in r.stdout
