"""Scale-out layout on loopback: nginx (sticky sessions, websockets) in front of 2 app processes.

Uses deploy/cluster.sh and the same protocol client as benchmarks/bench_load.py: a few
concurrent sessions each change a slider and must all get their updates, with no error and no
traceback in the servers' logs. Skipped where nginx is missing and cannot be installed (not root).
"""
import asyncio
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = [pytest.mark.deploy,
              pytest.mark.skipif(shutil.which("nginx") is None and os.geteuid() != 0,
                                 reason="nginx not installed and not root to install it")]


@pytest.fixture(scope="module")
def cluster():
    d = tempfile.mkdtemp(prefix="twomass-cluster-")
    env = dict(os.environ, TWOMASS_SESSION_LIFETIME_MS="2000", TWOMASS_CHECK_SESSIONS_MS="1000")
    try:
        out = subprocess.run(["bash", "deploy/cluster.sh", "start", d, "2"], cwd=ROOT, env=env,
                             capture_output=True, text=True, timeout=300)
        assert out.returncode == 0, out.stderr[-2000:]
        yield out.stdout.strip().splitlines()[-1], Path(d)
    finally:
        subprocess.run(["bash", "deploy/cluster.sh", "stop", d], cwd=ROOT, timeout=120)
        shutil.rmtree(d, ignore_errors=True)


def _run(coro, timeout=200):
    """Run ``coro`` to its end on a thread of its own (Playwright may leave a loop running here)."""
    t = threading.Thread(target=asyncio.run, args=(coro,))
    t.start()
    t.join(timeout)
    assert not t.is_alive(), "sessions did not finish in time"


def _served(d):
    """Websocket sessions each app process has opened so far (one entry per process)."""
    return [p.read_text().count("WebSocket connection opened") for p in sorted(d.glob("app*.log"))]


def test_concurrent_sessions_through_nginx(cluster):
    from protocol_client import session_run

    base, d = cluster
    latencies, errors = [], []

    async def sessions():
        await asyncio.wait_for(asyncio.gather(*[
            session_run(base + "/app", 3, 0.0, latencies, errors) for _ in range(6)]), 180)

    _run(sessions())
    assert not errors, errors[:3]
    assert len(latencies) == 18
    logs = "".join(p.read_text() for p in d.glob("app*.log"))
    assert "Traceback" not in logs
    assert sum(_served(d)) >= 6


def test_new_clients_are_spread_over_both_processes(cluster):
    """Each new client gets a random route key, so both processes get sessions.

    Random keys may all land on one process by chance (6 clients: ~5 %), so more new clients
    are opened, one at a time, until both have served one: with at most 30 new clients the
    chance of a false failure is below 1e-5 even at a 65/35 split of the hash ring.
    """
    from protocol_client import session_run

    base, d = cluster
    start = _served(d)
    errors = []

    async def until_both():
        for _ in range(30):
            await session_run(base + "/app", 0, 0.0, [], errors)
            await asyncio.sleep(0.2)   # the log line is written when the websocket opens
            if all(n > m for n, m in zip(_served(d), start)):
                return

    _run(until_both())
    assert not errors, errors[:3]
    served = [n - m for n, m in zip(_served(d), start)]
    assert len(served) == 2 and all(n > 0 for n in served), served


def test_cookie_pins_a_client_to_one_process(cluster):
    import urllib.request

    base, _ = cluster
    with urllib.request.urlopen(base + "/app", timeout=30) as r:
        cookie = r.headers["Set-Cookie"]
    assert cookie.startswith("twomass_route=")
    key = cookie.split(";")[0]
    req = urllib.request.Request(base + "/app", headers={"Cookie": key})
    with urllib.request.urlopen(req, timeout=30) as r:
        assert r.headers["Set-Cookie"].split(";")[0] == key   # same route key kept


def test_serve_script_refuses_wildcard_origin():
    out = subprocess.run(["sh", "deploy/serve.sh"], cwd=ROOT, capture_output=True, text=True,
                         env=dict(os.environ, TWOMASS_ORIGINS="*"), timeout=30)
    assert out.returncode == 2 and "refusing" in out.stderr
