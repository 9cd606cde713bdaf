"""Scale-out layout on loopback: nginx (sticky sessions, websockets) in front of 2 app processes.

Uses deploy/cluster.sh and the same protocol client as benchmarks/bench_load.py: a few
concurrent sessions each change a slider and must all get their updates, with no error and no
traceback in the servers' logs. The one nginx template (deploy/nginx.conf.template, rendered by
deploy/nginx.sh) is checked with ``nginx -t`` as the cluster renders it and as the compose proxy
renders it (the compose stack itself runs in scripts/docker_check.sh). Skipped where nginx is
missing and cannot be installed (not root).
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


def _nginx_t(conf: Path, prefix: Path) -> subprocess.CompletedProcess:
    """``nginx -t`` on ``conf`` with its own prefix (no root, nothing outside ``prefix``)."""
    return subprocess.run(["nginx", "-t", "-e", str(prefix / "test-error.log"), "-p", str(prefix),
                           "-c", str(conf)], capture_output=True, text=True, timeout=60)


def test_cluster_renders_the_template_to_a_config_nginx_accepts(cluster):
    _, d = cluster
    conf = d / "nginx.conf"
    text = conf.read_text()
    assert "@" not in text                                  # every placeholder filled
    ports = (d / "app.ports").read_text().split()
    servers = [line.split()[1] for line in text.splitlines() if line.strip().startswith("server ")
               and line.strip().endswith(";") and ":" in line]
    assert servers == [f"127.0.0.1:{p};" for p in ports]   # one upstream line per app process
    out = _nginx_t(conf, d)
    assert out.returncode == 0, out.stderr


def test_compose_proxy_renders_the_same_template_to_a_config_nginx_accepts(tmp_path):
    """The proxy of deploy/docker-compose.yml runs deploy/nginx.sh on deploy/nginx.conf.template
    (both mounted from the repository) with the environment the compose file gives it. Here the
    same script renders the same template with that environment and ``nginx -t`` checks the result.
    Two test-only substitutions, both outside the configuration's text: the prefix is a temporary
    directory (not the container's /tmp/nginx), and the upstream host names, which only Docker's
    DNS on the compose network resolves (``nginx -t`` resolves them), become distinct loopback
    addresses with the same ports. That the names are the compose file's app services, listening
    on the port the image serves, is asserted here; that they resolve and serve is
    scripts/docker_check.sh's compose stage (tests/test_docker.py)."""
    import yaml

    if shutil.which("nginx") is None:
        pytest.skip("nginx not installed")
    deploy = ROOT / "deploy"
    compose = yaml.safe_load((deploy / "docker-compose.yml").read_text())
    services, proxy = compose["services"], compose["services"]["proxy"]
    env = {k: str(v) for k, v in proxy["environment"].items()}
    # the command runs a mounted script; the script finds the template next to itself
    sh, script, mode = proxy["command"]
    assert (sh, mode) == ("sh", "run")
    mounts = {}
    for volume in proxy["volumes"]:
        source, target, *_ = volume.split(":")
        mounts[target] = (deploy / source).resolve()
        assert mounts[target].is_file(), volume
        assert Path(target).parent == Path(script).parent and Path(target).name == Path(source).name
    assert mounts[script] == deploy / "nginx.sh"
    assert (deploy / "nginx.conf.template") in mounts.values()
    # the published port reaches the port nginx listens on
    assert [str(p).rsplit(":", 1)[-1] for p in proxy["ports"]] == [env["TWOMASS_PROXY_LISTEN"]]
    # upstreams: each app service once, on the image's port (5006 unless a service sets another)
    upstreams = env["TWOMASS_UPSTREAMS"].split()
    apps = [name for name, svc in services.items() if "build" in svc]     # the app image's
    assert sorted(u.rsplit(":", 1)[0] for u in upstreams) == sorted(apps) and len(apps) >= 2
    for u in upstreams:
        host, port = u.rsplit(":", 1)
        assert port == str(services[host].get("environment", {}).get("TWOMASS_PORT", 5006)), u
    loopback = " ".join(f"127.0.0.{i}:{u.rsplit(':', 1)[1]}" for i, u in enumerate(upstreams, 1))
    out = subprocess.run(["sh", str(mounts[script]), "check"], capture_output=True, text=True,
                         env={**os.environ, **env, "TWOMASS_UPSTREAMS": loopback,
                              "TWOMASS_PROXY_PREFIX": str(tmp_path)}, timeout=60)
    assert out.returncode == 0, out.stderr
    text = (tmp_path / "nginx.conf").read_text()
    assert [line.split()[1] for line in text.splitlines()
            if line.strip().startswith("server 127.0.0.")] == [f"{u};" for u in loopback.split()]
    assert f"listen {env['TWOMASS_PROXY_LISTEN']};" in text
    assert f"error_log {env['TWOMASS_PROXY_ERROR_LOG']} warn;" in text


def test_renderer_refuses_values_that_would_break_out_of_a_directive(tmp_path):
    for bad in ("app1:5006; include /etc/passwd", "app1:5006}", ""):
        out = subprocess.run(["sh", "deploy/nginx.sh", "render"], cwd=ROOT, capture_output=True,
                             text=True, env=dict(os.environ, TWOMASS_UPSTREAMS=bad,
                                                 TWOMASS_PROXY_PREFIX=str(tmp_path)), timeout=30)
        assert out.returncode != 0 and "include" not in out.stdout, bad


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
