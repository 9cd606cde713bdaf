"""Load and soak: K concurrent sessions over the real Bokeh websocket protocol.

Run:  python benchmarks/bench_load.py [--changes 20] [--soak 500] [--ks 1,10,30]

Each session is a ``bokeh.client`` session (its own thread and IOLoop) that opens the app,
then changes the "Load inertia error" slider ``--changes`` times, each time waiting until the
server's new ``time_fast`` data has arrived. Reported per layout (one process; nginx + 2
processes from deploy/cluster.sh) and K: errors, p50/p95 update latency, and server memory
(RSS of the app processes) before, during and after; then ``--soak`` sessions come and go and the
memory after them is compared with the start. Loopback only, bounded in count and time.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 60.0


def rss_mb(pids) -> float:
    total = 0
    for pid in pids:
        try:
            with open(f"/proc/{pid}/status") as fh:
                for line in fh:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1])
        except OSError:
            pass
    return total / 1024


def app_pids(parent_pids):
    """The python processes serving the app (children of the launchers included)."""
    out = set()
    for pid in parent_pids:
        out.add(pid)
        with contextlib.suppress(OSError):
            for child in Path(f"/proc/{pid}/task/{pid}/children").read_text().split():
                out.add(int(child))
    return [p for p in out if Path(f"/proc/{p}/cmdline").exists()
            and b"panel" in Path(f"/proc/{p}/cmdline").read_bytes()]


def one_session(url, changes, latencies, errors, hold: threading.Event | None = None):
    """Open a session, change a slider `changes` times, record latencies (s) and errors."""
    import panel  # noqa: F401  (registers Panel's models for the client document)
    from bokeh.client import pull_session
    from bokeh.events import DocumentReady
    from bokeh.models import Slider

    try:
        session = pull_session(url=url)
    except Exception as exc:  # noqa: BLE001 - every failure is counted, not raised
        errors.append(f"connect: {exc!r}"[:200])
        return
    doc = session.document
    src = doc.get_model_by_name("time_fast")
    sliders = [m for m in doc.models if isinstance(m, Slider) and m.title.startswith("Load inertia")]
    if src is None or not sliders:
        errors.append("document lacks time_fast or the slider")
        session.close()
        return
    slider = sliders[0]
    # what BokehJS sends once the page is rendered; Panel sends held updates only after it
    doc.callbacks.send_event(DocumentReady())
    state = {"i": 0, "t0": 0.0, "values": [round(-0.3 + 0.03 * k, 2) for k in range(changes)]}
    timer = {}

    def fail(why):
        errors.append(why)
        session.close()

    def step():
        if state["i"] >= changes:
            if hold is not None:
                hold.wait(TIMEOUT)
            session.close()
            return
        state["t0"] = time.perf_counter()
        slider.value = state["values"][state["i"]]
        timer["h"] = session._connection.io_loop.call_later(
            TIMEOUT, lambda: fail(f"no update within {TIMEOUT:.0f} s"))

    def on_data(attr, old, new):
        if not state["t0"]:
            return
        latencies.append(time.perf_counter() - state["t0"])
        session._connection.io_loop.remove_timeout(timer["h"])
        state["t0"] = 0.0
        state["i"] += 1
        doc.add_next_tick_callback(step)

    src.on_change("data", on_data)
    doc.add_next_tick_callback(step)
    try:
        session._loop_until_closed()
    except Exception as exc:  # noqa: BLE001
        errors.append(f"loop: {exc!r}"[:200])


def run_k(url, k, changes, pids):
    latencies, errors = [], []
    hold = threading.Event()
    threads = [threading.Thread(target=one_session, args=(url, changes, latencies, errors, hold),
                                daemon=True) for _ in range(k)]
    mem0 = rss_mb(pids)
    t0 = time.perf_counter()
    for t in threads:
        t.start()
    peak = mem0
    while any(t.is_alive() for t in threads) and time.perf_counter() - t0 < TIMEOUT * 3:
        peak = max(peak, rss_mb(pids))
        if len(latencies) + len(errors) >= k * changes or (
                len(latencies) >= k * changes - len(errors) * changes):
            hold.set()
        time.sleep(0.2)
    hold.set()
    for t in threads:
        t.join(10)
    expected = k * changes
    if len(latencies) < expected and not errors:
        errors.append(f"{expected - len(latencies)} updates missing")
    lat = sorted(latencies) or [float("nan")]
    p95 = lat[min(len(lat) - 1, int(0.95 * len(lat)))]
    return {"k": k, "errors": len(errors), "first_error": errors[:1], "n": len(latencies),
            "p50": statistics.median(lat), "p95": p95, "mem_before": mem0, "mem_peak": peak,
            "mem_after": rss_mb(pids), "seconds": time.perf_counter() - t0}


def soak(url, n, pids, batch=10):
    mem0 = rss_mb(pids)
    errors = []
    for start in range(0, n, batch):
        lat, err = [], []
        threads = [threading.Thread(target=one_session, args=(url, 1, lat, err), daemon=True)
                   for _ in range(min(batch, n - start))]
        for t in threads:
            t.start()
        for t in threads:
            t.join(TIMEOUT)
        errors += err
    time.sleep(8.0)  # servers started here drop unused sessions after 2 s, checked every 1 s
    return mem0, rss_mb(pids), len(errors)


def wait_http(url, timeout=120):
    t0 = time.time()
    while time.time() - t0 < timeout:
        with contextlib.suppress(OSError):
            if urllib.request.urlopen(url, timeout=3).status == 200:
                return
        time.sleep(0.3)
    raise RuntimeError(f"{url} did not answer")


@contextlib.contextmanager
def single(env):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    e = dict(os.environ, TWOMASS_PORT=str(port), TWOMASS_ADDRESS="127.0.0.1", **env)
    proc = subprocess.Popen(["sh", "deploy/serve.sh"], cwd=ROOT, env=e, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        wait_http(f"http://127.0.0.1:{port}/liveness")
        yield f"http://127.0.0.1:{port}/app", app_pids([proc.pid])
    finally:
        proc.terminate()
        proc.wait(20)


@contextlib.contextmanager
def cluster(env, n=2):
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run(["bash", "deploy/cluster.sh", "start", d, str(n)], cwd=ROOT,
                             env=dict(os.environ, **env), capture_output=True, text=True,
                             check=True)
        base = out.stdout.strip().splitlines()[-1]
        try:
            pids = [int(p) for p in Path(d, "app.pids").read_text().split()]
            wait_http(base + "/app")
            yield base + "/app", app_pids(pids)
        finally:
            subprocess.run(["bash", "deploy/cluster.sh", "stop", d], cwd=ROOT, check=False)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--changes", type=int, default=20)
    ap.add_argument("--ks", default="1,10,30")
    ap.add_argument("--soak", type=int, default=500)
    args = ap.parse_args()
    ks = [int(k) for k in args.ks.split(",")]
    env = {"TWOMASS_SESSION_LIFETIME_MS": "2000", "TWOMASS_CHECK_SESSIONS_MS": "1000"}
    results = {}
    for layout, ctx in (("1 process", single), ("nginx + 2 processes", cluster)):
        with ctx(env) as (url, pids):
            one_session(url, 2, [], [])  # warm the server (imports, kernels)
            time.sleep(4.0)              # ... and let that session be dropped
            start_mem = rss_mb(pids)
            for k in ks:
                r = run_k(url, k, args.changes, pids)
                results[(layout, k)] = r
                print(f"{layout:<20} K={k:<3} errors={r['errors']} updates={r['n']:<4} "
                      f"p50={r['p50'] * 1e3:6.0f} ms  p95={r['p95'] * 1e3:6.0f} ms  "
                      f"RSS before/peak/after {r['mem_before']:.0f}/{r['mem_peak']:.0f}/"
                      f"{r['mem_after']:.0f} MB  ({r['seconds']:.0f} s) {r['first_error'] or ''}",
                      flush=True)
            if layout == "nginx + 2 processes" and args.soak:
                m0, m1, nerr = soak(url, args.soak, pids)
                print(f"soak: {args.soak} sessions came and went, errors={nerr}; RSS at the start "
                      f"of this layout {start_mem:.0f} MB, before the soak {m0:.0f} MB, after "
                      f"{m1:.0f} MB (delta to the start {m1 - start_mem:+.0f} MB; target within "
                      f"50 MB)", flush=True)
    if (("nginx + 2 processes", 1) in results) and (("nginx + 2 processes", max(ks)) in results):
        r1, rk = results[("nginx + 2 processes", 1)], results[("nginx + 2 processes", max(ks))]
        print(f"nginx + 2 processes: p95 at K={max(ks)} / p95 at K=1 = {rk['p95'] / r1['p95']:.2f}x "
              f"(target <= 3x)")


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    main()
