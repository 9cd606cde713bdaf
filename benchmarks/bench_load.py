"""Load and soak: K concurrent sessions over the real Bokeh websocket protocol.

Run:  python benchmarks/bench_load.py [--changes 20] [--soak 500] [--ks 1,10,30]

Each session (benchmarks/protocol_client.py: what a browser tab does on the wire, all sessions
on one event loop) loads the page, opens the websocket, pulls the document, then changes the
"Load inertia error" slider ``--changes`` times, each time waiting until the server's new
``time_fast`` data has arrived, with a pause of ``--think`` s on average (uniform 0.5-1.5 x)
before each change: a class of students who look at the plots between changes. Reported per
layout (one process; nginx + 2 processes from deploy/cluster.sh) and K: errors, p50/p95 update
latency, and server memory (RSS of the app processes) before, during and after. With 2
processes, K = max is also run with no pauses at all (a stress figure, every session changing
back to back), and then ``--soak`` sessions come and go and the memory after them is compared
with the start. Loopback only, bounded in count and time.
"""
from __future__ import annotations

import argparse
import asyncio
import contextlib
import os
import random
import statistics
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path

from protocol_client import session_run

ROOT = Path(__file__).resolve().parents[1]

TIMEOUT = 60.0
#: mean pause between a session's changes (s): a student looks at the new plots first
THINK = 2.0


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


async def _run_k(url, k, changes, think, pids):
    """K concurrent sessions; samples the servers' RSS while they run."""
    latencies, errors = [], []
    hold = asyncio.Event()
    rng = random.Random(k)
    mem0 = rss_mb(pids)
    t0 = time.perf_counter()
    tasks = [asyncio.ensure_future(session_run(url, changes, think, latencies, errors, rng, hold))
             for _ in range(k)]
    peak = mem0
    while len(latencies) + len(errors) * changes < k * changes and \
            time.perf_counter() - t0 < TIMEOUT * 3 and not all(t.done() for t in tasks):
        peak = max(peak, rss_mb(pids))
        await asyncio.sleep(0.2)
    peak = max(peak, rss_mb(pids))      # every session still open here
    hold.set()
    await asyncio.wait(tasks, timeout=30)
    seconds = time.perf_counter() - t0
    if len(latencies) < k * changes and not errors:
        errors.append(f"{k * changes - len(latencies)} updates missing")
    lat = sorted(latencies) or [float("nan")]
    return {"k": k, "errors": len(errors), "first_error": errors[:1], "n": len(latencies),
            "p50": statistics.median(lat), "p95": lat[min(len(lat) - 1, int(0.95 * len(lat)))],
            "mem_before": mem0, "mem_peak": peak, "mem_after": rss_mb(pids), "seconds": seconds}


def run_k(url, k, changes, think, pids):
    return asyncio.run(_run_k(url, k, changes, think, pids))


async def _soak(url, n, batch):
    errors = []
    for start in range(0, n, batch):
        lat = []
        await asyncio.gather(*[session_run(url, 1, 0.0, lat, errors)
                               for _ in range(min(batch, n - start))])
    return errors


def soak(url, n, pids, batch=10):
    mem0 = rss_mb(pids)
    errors = asyncio.run(_soak(url, n, batch))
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
def cluster_state(env, n=2):
    """nginx + ``n`` processes (deploy/cluster.sh); yields ``(url, app pids, state dir)``.

    The state dir holds the servers' logs (``app1.log``...) and ``nginx.pid``. Everything
    started is stopped on the way out, also when the start itself fails or is interrupted.
    """
    with tempfile.TemporaryDirectory() as d:
        try:
            out = subprocess.run(["bash", "deploy/cluster.sh", "start", d, str(n)], cwd=ROOT,
                                 env=dict(os.environ, **env), capture_output=True, text=True,
                                 check=True)
            base = out.stdout.strip().splitlines()[-1]
            pids = [int(p) for p in Path(d, "app.pids").read_text().split()]
            wait_http(base + "/app")
            yield base + "/app", app_pids(pids), d
        finally:
            subprocess.run(["bash", "deploy/cluster.sh", "stop", d], cwd=ROOT, check=False)


@contextlib.contextmanager
def cluster(env, n=2):
    with cluster_state(env, n) as (url, pids, _):
        yield url, pids


def _line(label, r):
    return (f"{label:<34} errors={r['errors']} updates={r['n']:<4} p50={r['p50'] * 1e3:6.0f} ms  "
            f"p95={r['p95'] * 1e3:6.0f} ms  RSS before/peak/after {r['mem_before']:.0f}/"
            f"{r['mem_peak']:.0f}/{r['mem_after']:.0f} MB  ({r['seconds']:.0f} s) "
            f"{r['first_error'] or ''}")


def _bounded(kind, lo, hi):
    """An argparse type: ``kind`` in [lo, hi] (bounded work), or a clear usage error."""
    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not lo <= value <= hi:        # also refuses nan
            raise argparse.ArgumentTypeError(f"{text} is outside [{lo:g}, {hi:g}]")
        return value
    return parse


def _ks(text):
    """``--ks``: comma-separated session counts, each in [1, 200]."""
    return [_bounded(int, 1, 200)(k) for k in text.split(",")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--changes", type=_bounded(int, 1, 1000), default=20)
    ap.add_argument("--ks", type=_ks, default=[1, 10, 30],
                    help="concurrent sessions, comma-separated (each 1-200)")
    ap.add_argument("--think", type=_bounded(float, 0.0, 60.0), default=THINK,
                    help="mean pause (s) between a session's changes (uniform 0.5-1.5 x; 0-60)")
    ap.add_argument("--soak", type=_bounded(int, 0, 100_000), default=500)
    args = ap.parse_args()
    ks = args.ks
    env = {"TWOMASS_SESSION_LIFETIME_MS": "2000", "TWOMASS_CHECK_SESSIONS_MS": "1000"}
    results = {}
    for layout, ctx in (("1 process", single), ("nginx + 2 processes", cluster)):
        with ctx(env) as (url, pids):
            asyncio.run(session_run(url, 2, 0.0, [], []))  # warm the server (imports, kernels)
            time.sleep(4.0)                                 # ... and let that session be dropped
            start_mem = rss_mb(pids)
            for k in ks:
                results[(layout, k)] = r = run_k(url, k, args.changes, args.think, pids)
                print(_line(f"{layout}, K={k}", r), flush=True)
            if layout == "nginx + 2 processes":
                r = run_k(url, max(ks), args.changes, 0.0, pids)
                print(_line(f"{layout}, K={max(ks)}, no pauses", r) + " (stress, no target)",
                      flush=True)
                if args.soak:
                    m0, m1, nerr = soak(url, args.soak, pids)
                    print(f"soak: {args.soak} sessions came and went, errors={nerr}; RSS at the "
                          f"start of this layout {start_mem:.0f} MB, before the soak {m0:.0f} MB, "
                          f"after {m1:.0f} MB (delta to the start {m1 - start_mem:+.0f} MB; "
                          f"target within 50 MB)", flush=True)
    if (("nginx + 2 processes", 1) in results) and (("nginx + 2 processes", max(ks)) in results):
        r1, rk = results[("nginx + 2 processes", 1)], results[("nginx + 2 processes", max(ks))]
        print(f"nginx + 2 processes, {args.think:g} s pauses: p95 at K={max(ks)} / p95 at K=1 = "
              f"{rk['p95'] / r1['p95']:.2f}x (target <= 3x)")


if __name__ == "__main__":
    main()
