#!/usr/bin/env bash
# Build the image, run it, wait for healthy, fetch /app and drive one browser check; then, while
# browser sessions are open, compute robustness maps in them and in a second process inside the
# container, several at once, and check that numba's threading layer is a thread-safe one (not
# `workqueue`, issue 12), that the server logged it once, and that it still answers and stays
# healthy. Then bring up deploy/docker-compose.yml for real (two app containers behind the nginx
# proxy, which renders deploy/nginx.conf.template with deploy/nginx.sh) and drive browser sessions
# through the proxy until both app containers have served one, each changing a slider and waiting
# for the new data. Finally remove everything this script started -- also on failure. A private
# Docker engine (own socket, data and exec roots, no default bridge, no iptables) is started so that
# any other engine on the machine is left alone; the build and the single container use the host
# network on a free loopback port, the compose stack its own bridge network with the proxy
# published on another free port. No public registry is reachable: python:3.11-slim and
# nginx:stable are local stand-ins built from Debian packages (debootstrap).
#   TWOMASS_DOCKERFILE   Dockerfile to build (default: ./Dockerfile), e.g. an older one to see the
#                        check fail
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
WORK=$(mktemp -d /tmp/twomass-docker.XXXXXX)
SOCK="unix://$WORK/docker.sock"
DOCKER=(docker -H "$SOCK")
IMAGE=twomass:check
DOCKERFILE=$(realpath "${TWOMASS_DOCKERFILE:-Dockerfile}")
NAME="twomass-check-$$"
DOCKERD_PID=""
NGINX_ROOTFS_PID=""
COMPOSE_UP=""
# docker-compose (Debian's 1.29, which reads the same Compose file as `docker compose`) talks to the
# private engine through DOCKER_HOST
COMPOSE=(env DOCKER_HOST="$SOCK" docker-compose -p "$NAME" -f "$ROOT/deploy/docker-compose.yml")
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
export TWOMASS_PROXY_PORT=8080   # the compose proxy's published port, set to a free one below

cleanup() {
    status=$?
    set +e
    if [ -n "$NGINX_ROOTFS_PID" ]; then
        kill "$NGINX_ROOTFS_PID" 2>/dev/null; wait "$NGINX_ROOTFS_PID" 2>/dev/null
    fi
    if [ "$status" != 0 ] && [ -n "$DOCKERD_PID" ]; then
        echo "== failed ($status): container log"; "${DOCKER[@]}" logs "$NAME" 2>&1 | tail -40
        [ -n "$COMPOSE_UP" ] && { echo "== compose logs"; "${COMPOSE[@]}" logs --no-color --tail 30 2>&1; }
    fi
    if [ -n "$DOCKERD_PID" ]; then
        "${DOCKER[@]}" rm -f "$NAME" >/dev/null 2>&1
        [ -n "$COMPOSE_UP" ] && "${COMPOSE[@]}" down --volumes --remove-orphans --timeout 5 >/dev/null 2>&1
        "${DOCKER[@]}" rmi -f "$IMAGE" twomass:latest python:3.11-slim nginx:stable >/dev/null 2>&1
        kill "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 50); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 0.2; done
        kill -9 "$DOCKERD_PID" 2>/dev/null
    fi
    # the engine leaves bind mounts (network namespaces) under its roots: unmount, then remove
    awk -v w="$WORK" 'index($2, w) == 1 {print $2}' /proc/mounts | sort -r | while read -r m; do
        umount -l "$m" 2>/dev/null
    done
    rm -rf "$WORK"
    exit "$status"
}
trap cleanup EXIT

if ! command -v dockerd >/dev/null || ! command -v debootstrap >/dev/null \
        || ! command -v docker-compose >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends docker.io debootstrap \
        docker-compose >/dev/null
fi

# overlay2 where the kernel can mount an overlay on $WORK's file system: vfs copies the whole
# file system for every layer (the build took ~5 min with it on 2026-12-17, RESULTS.md)
DRIVER=vfs
mkdir -p "$WORK/ov/l" "$WORK/ov/u" "$WORK/ov/w" "$WORK/ov/m"
if mount -t overlay overlay -o "lowerdir=$WORK/ov/l,upperdir=$WORK/ov/u,workdir=$WORK/ov/w" \
        "$WORK/ov/m" 2>/dev/null; then
    umount "$WORK/ov/m"; DRIVER=overlay2
fi
rm -rf "$WORK/ov"
echo "== private docker engine in $WORK (storage driver $DRIVER)"
dockerd --data-root "$WORK/data" --exec-root "$WORK/exec" --pidfile "$WORK/dockerd.pid" \
    -H "$SOCK" --storage-driver="$DRIVER" --bridge=none --iptables=false --ip-forward=false \
    --ip-masq=false > "$WORK/dockerd.log" 2>&1 &
DOCKERD_PID=$!
for _ in $(seq 100); do "${DOCKER[@]}" info >/dev/null 2>&1 && break; sleep 0.3; done
"${DOCKER[@]}" info >/dev/null

MIRROR=$(awk '/^URIs:/{print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
# the nginx:stable stand-in's root file system is made in the background, while the image builds
debootstrap --variant=minbase --include=nginx-light bookworm "$WORK/rootfs-nginx" ${MIRROR:+"$MIRROR"} \
    > "$WORK/debootstrap-nginx.log" 2>&1 &
NGINX_ROOTFS_PID=$!
echo "== local stand-in for python:3.11-slim (no public registry is reachable)"
t0=$(date +%s)
debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates,curl \
    bookworm "$WORK/rootfs" ${MIRROR:+"$MIRROR"} > "$WORK/debootstrap.log" 2>&1
cp /usr/local/share/ca-certificates/*.crt "$WORK/rootfs/usr/local/share/ca-certificates/" 2>/dev/null || true
chroot "$WORK/rootfs" update-ca-certificates >/dev/null 2>&1
ln -sf /usr/bin/python3 "$WORK/rootfs/usr/local/bin/python"
ln -sf /usr/bin/pip3 "$WORK/rootfs/usr/local/bin/pip"
tar -C "$WORK/rootfs" -c . | "${DOCKER[@]}" import -c 'ENV PIP_BREAK_SYSTEM_PACKAGES=1' \
    -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' - python:3.11-slim >/dev/null
rm -rf "$WORK/rootfs"
echo "   made in $(( $(date +%s) - t0 )) s"

echo "== docker build ($DOCKERFILE)"
t0=$(date +%s)
"${DOCKER[@]}" build --network host -f "$DOCKERFILE" -t "$IMAGE" "$ROOT" > "$WORK/build.log" 2>&1 \
    || { tail -30 "$WORK/build.log"; exit 1; }
echo "   built in $(( $(date +%s) - t0 )) s"

PORT=$(free_port)
echo "== docker run on 127.0.0.1:$PORT"
"${DOCKER[@]}" run -d --name "$NAME" --network host -e TWOMASS_PORT="$PORT" \
    -e TWOMASS_ADDRESS=127.0.0.1 -e TWOMASS_ORIGINS="127.0.0.1:$PORT,localhost:$PORT" \
    --read-only --tmpfs /tmp "$IMAGE" >/dev/null
for _ in $(seq 120); do
    state=$("${DOCKER[@]}" inspect -f '{{.State.Health.Status}}' "$NAME" 2>/dev/null || echo gone)
    [ "$state" = healthy ] && break
    [ "$state" = gone ] && break
    sleep 1
done
echo "   health: $state"
[ "$state" = healthy ] || { "${DOCKER[@]}" logs "$NAME" 2>&1 | tail -30; exit 1; }
# the kernels compiled at build come from the seed copied to the writable cache, not compiled again
if "${DOCKER[@]}" logs "$NAME" 2>&1 | grep 'no writable numba cache'; then
    echo "the server found no writable numba cache: kernels compiled at start"; exit 1
fi
user=$("${DOCKER[@]}" exec "$NAME" id -u)
[ "$user" != 0 ] || { echo "container runs as root"; exit 1; }
"${DOCKER[@]}" exec "$NAME" sh -c 'touch /srv/twomass/app/x 2>/dev/null' && { echo "app code is writable"; exit 1; }
echo "   runs as uid $user; app code read-only"
code=$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$PORT/app")
echo "   GET /app -> $code"
[ "$code" = 200 ]
python3 scripts/check_page.py "http://127.0.0.1:$PORT/app"

echo "== concurrent maps while browser sessions are open"
t0=$(date +%s)
started=$("${DOCKER[@]}" inspect -f '{{.State.StartedAt}}' "$NAME")
# inside the container, a second Python process: 3 threads computing maps at once, first through
# run_batch's lock (as the app does), then with the lock removed, so that the threading layer alone
# takes concurrent parallel launches (workqueue aborts the process there: exit 134)
cat > "$WORK/maps.py" <<'PY'
import contextlib, sys, threading, time
import numba
import twomass as tm
from twomass import _kernel as K

def concurrent_maps(label, n=3):
    errors = []
    def work():
        try:
            m = tm.robustness_map(tm.Scenario(), n_ratio=10, n_error=10)
            assert m.metrics["fast"]["overshoot"].shape == (10, 10)
        except Exception as exc:
            errors.append(repr(exc))
    t0 = time.perf_counter()
    threads = [threading.Thread(target=work) for _ in range(n)]
    for t in threads: t.start()
    for t in threads: t.join()
    print(f"   container: {n} concurrent maps ({label}) in {time.perf_counter() - t0:.1f} s, "
          f"errors: {errors or 'none'}", flush=True)
    return not errors

ok = concurrent_maps("through run_batch's lock")
print(f"   container: numba threading layer: {numba.threading_layer()}", flush=True)
K._BATCH_LOCK = contextlib.nullcontext()
ok = concurrent_maps("lock removed") and ok
sys.exit(0 if ok else 1)
PY
# on the host: 3 browser sessions; each computes a map while the container process runs, then
# shows another metric (a websocket round trip after the load); no session may lose its websocket
cat > "$WORK/sessions.py" <<'PY'
import subprocess, sys, time
from playwright.sync_api import sync_playwright

url, maps_py, exec_cmd = sys.argv[1], sys.argv[2], sys.argv[3:]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DATA = """() => window.Bokeh && Bokeh.documents.length > 0 && ['time_fast', 'time_slow'].every(n => {
    const m = Bokeh.documents[0].get_model_by_name(n); return m && m.data.t && m.data.t.length > 0; })"""
IMAGE = """() => { const s = Bokeh.documents[0].get_model_by_name('robustness_fast');
    if (!s || !s.data.image || s.data.image.length !== 1) return ''; const im = s.data.image[0];
    return (Array.isArray(im) ? im.flat(2) : Array.from(im)).join(','); }"""
problems = []
with sync_playwright() as p:
    browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
    pages = []
    for k in range(3):
        page = browser.new_page()
        page.on("console", lambda m, k=k: (m.type == "error" or "Lost websocket" in m.text)
                and problems.append(f"session {k}: console {m.type}: {m.text}"))
        page.on("pageerror", lambda e, k=k: problems.append(f"session {k}: page error: {e}"))
        page.goto(url, timeout=60000)
        page.wait_for_function(DATA, timeout=60000)
        page.locator(".bk-tab", has_text="Robustness map").first.click()
        page.locator("select").filter(has_text="30").first.select_option("10")
        pages.append(page)
    print(f"   {len(pages)} browser sessions open", flush=True)
    t0 = time.perf_counter()
    proc = subprocess.Popen(exec_cmd + ["python", "-c", open(maps_py).read()],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    for page in pages:
        page.get_by_role("button", name="Compute maps").click()
    drawn = []
    for k, page in enumerate(pages):
        try:
            left_ms = 120000 - 1000 * (time.perf_counter() - t0)
            page.wait_for_function(IMAGE, timeout=max(1000, left_ms))
            drawn.append(page)
        except Exception as exc:
            problems.append(f"session {k}: no map within 120 s ({type(exc).__name__})")
    print(f"   server: a map in {len(drawn)} of the {len(pages)} sessions in "
          f"{time.perf_counter() - t0:.1f} s", flush=True)
    try:
        out, _ = proc.communicate(timeout=240)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        problems.append("the container's map process timed out")
    print(out.rstrip(), flush=True)
    if proc.returncode != 0:
        problems.append(f"the container's map process failed (exit {proc.returncode})")
    for k, page in enumerate(drawn):
        before = page.evaluate(IMAGE)
        page.locator("select").filter(has_text="IAE").first.select_option(
            label="IAE ∫|ω_ref − ω_L| dt (rad)")
        try:
            page.wait_for_function(f"() => {{ const now = ({IMAGE})(); return now && now !== "
                                   f"{before!r}; }}", timeout=30000)
        except Exception as exc:
            problems.append(f"session {k}: no redraw after the maps ({type(exc).__name__})")
    print(f"   all sessions answered after the maps ({time.perf_counter() - t0:.1f} s)", flush=True)
    browser.close()
for line in problems:
    print("   PROBLEM", line, flush=True)
sys.exit(1 if problems else 0)
PY
failed=""
# (-w /tmp: the process imports the installed twomass, as the server does, not /srv/twomass/twomass)
python3 "$WORK/sessions.py" "http://127.0.0.1:$PORT/app" "$WORK/maps.py" "${DOCKER[@]}" exec -w /tmp "$NAME" \
    | tee "$WORK/sessions.log" || failed="$failed; concurrent maps or sessions failed"
layer=$(sed -n 's/^   container: numba threading layer: //p' "$WORK/sessions.log")
echo "   numba threading layer in the container: ${layer:-?}"
case "$layer" in tbb|omp) ;; *) failed="$failed; threading layer '${layer:-?}' is not thread-safe";; esac
for path in /liveness /app; do
    code=$(curl -s -o /dev/null -w '%{http_code}' "http://127.0.0.1:$PORT$path")
    echo "   GET $path -> $code"
    [ "$code" = 200 ] || failed="$failed; GET $path -> $code"
done
# the same server process still runs, and a health probe made after the load passes
read -r running restarts now_started < <("${DOCKER[@]}" inspect \
    -f '{{.State.Running}} {{.RestartCount}} {{.State.StartedAt}}' "$NAME" 2>/dev/null || echo "gone - -")
[ "$running" = true ] && [ "$now_started" = "$started" ] \
    || failed="$failed; container not running as before (running=$running, started $started -> $now_started)"
health() {
    "${DOCKER[@]}" inspect -f '{{json .State.Health}}' "$NAME" 2>/dev/null | python3 -c '
import json, sys
h = json.load(sys.stdin); last = (h.get("Log") or [{}])[-1]
print(h.get("Status"), last.get("ExitCode"), last.get("Start"))' 2>/dev/null || echo "gone - -"
}
read -r _ _ probe0 < <(health)
for _ in $(seq 30); do
    read -r hstate hcode probe < <(health)
    [ "$probe" != "$probe0" ] && break
    sleep 1
done
echo "   after the maps: running=$running, restarts=$restarts, health: $hstate (probe exit $hcode)"
[ "$probe" != "$probe0" ] && [ "$hstate" = healthy ] && [ "$hcode" = 0 ] \
    || failed="$failed; no passing health probe after the maps ($hstate, exit $hcode)"
"${DOCKER[@]}" logs "$NAME" > "$WORK/container.log" 2>&1
grep 'numba threading layer' "$WORK/container.log" | sed 's/^/   log: /' || true
n_lines=$(grep -c 'numba threading layer: ' "$WORK/container.log" || true)
grep -Eq 'numba threading layer: (tbb|omp)$' "$WORK/container.log" && [ "$n_lines" = 1 ] \
    || failed="$failed; the server log has $n_lines threading-layer lines, wanted one naming tbb or omp"
if grep -Eq 'Concurrent access|is terminating' "$WORK/container.log"; then
    failed="$failed; numba reported concurrent access in the server"
fi
echo "   concurrency check took $(( $(date +%s) - t0 )) s"
if [ -n "$failed" ]; then echo "concurrency check FAILED: ${failed#; }"; exit 1; fi
if "${DOCKER[@]}" logs "$NAME" 2>&1 | grep -q Traceback; then
    echo "traceback in the container log"; "${DOCKER[@]}" logs "$NAME" 2>&1 | tail -30; exit 1
fi

echo "== compose: deploy/docker-compose.yml, two app containers behind the nginx proxy"
t0=$(date +%s)
"${DOCKER[@]}" rm -f "$NAME" >/dev/null   # its memory and cores go to the stack
# the stand-in for nginx:stable: Debian's nginx on a minimal Debian, as the python:3.11-slim one
wait "$NGINX_ROOTFS_PID" || { NGINX_ROOTFS_PID=""; tail -20 "$WORK/debootstrap-nginx.log"; exit 1; }
NGINX_ROOTFS_PID=""
rm -rf "$WORK"/rootfs-nginx/var/cache/apt/archives/*.deb "$WORK"/rootfs-nginx/var/lib/apt/lists/* \
    "$WORK"/rootfs-nginx/usr/share/{doc,info,locale,man}
tar -C "$WORK/rootfs-nginx" -c . | "${DOCKER[@]}" import \
    -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' -c 'EXPOSE 80' \
    -c 'CMD ["nginx", "-g", "daemon off;"]' - nginx:stable >/dev/null
rm -rf "$WORK/rootfs-nginx"
# the image just built and checked is the compose file's twomass:latest (no second build)
"${DOCKER[@]}" tag "$IMAGE" twomass:latest
TWOMASS_PROXY_PORT=$(free_port)
COMPOSE_UP=1
"${COMPOSE[@]}" up -d --no-build > "$WORK/compose-up.log" 2>&1 || { cat "$WORK/compose-up.log"; exit 1; }
apps=()
for svc in app1 app2; do apps+=("$("${COMPOSE[@]}" ps -q "$svc")"); done
proxy=$("${COMPOSE[@]}" ps -q proxy)
for _ in $(seq 120); do
    states=$("${DOCKER[@]}" inspect -f '{{.State.Health.Status}}' "${apps[@]}" 2>/dev/null | sort -u | xargs)
    [ "$states" = healthy ] && break
    case "$states" in *unhealthy*|"") break;; esac
    sleep 1
done
echo "   app containers: ${states:-gone} after $(( $(date +%s) - t0 )) s; proxy on 127.0.0.1:$TWOMASS_PROXY_PORT"
[ "$states" = healthy ] || exit 1
for c in "${apps[@]}"; do
    if "${DOCKER[@]}" logs "$c" 2>&1 | grep 'no writable numba cache'; then
        echo "an app container found no writable numba cache: kernels compiled at start"; exit 1
    fi
done
# a new browser context (no cookie yet) per session: the proxy gives each a random route key; go
# on until both app containers have served a websocket. Each session presses a slider key and
# waits until the page shows the new time responses (a change round-trips through the proxy).
cat > "$WORK/compose_sessions.py" <<'PY'
import subprocess, sys, time
from playwright.sync_api import sync_playwright

url, docker, apps = sys.argv[1], ["docker", "-H", sys.argv[2]], sys.argv[3:]
ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync"]
DATA = """() => window.Bokeh && Bokeh.documents.length > 0 && ['time_fast', 'time_slow'].every(n => {
    const m = Bokeh.documents[0].get_model_by_name(n); return m && m.data.t && m.data.t.length > 0; })"""
OMEGA_L = "() => Array.from(Bokeh.documents[0].get_model_by_name('time_fast').data.omega_L)"
# new data, all finite, that differ from the old (in length or somewhere in value)
NEW = """(old) => { const d = Array.from(Bokeh.documents[0].get_model_by_name('time_fast').data.omega_L);
    return d.length > 0 && d.every(Number.isFinite)
        && (d.length !== old.length || d.some((v, i) => v !== old[i])); }"""
ERR_JL = "() => new URLSearchParams(location.search).get('err_JL')"

def served():
    """Websockets each app container has opened so far."""
    logs = [subprocess.run(docker + ["logs", c], capture_output=True, text=True) for c in apps]
    return [(r.stdout + r.stderr).count("WebSocket connection opened") for r in logs]

problems, start, t0 = [], served(), time.perf_counter()
with sync_playwright() as p:
    browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=ARGS)
    for k in range(20):
        context = browser.new_context()
        page = context.new_page()
        page.on("console", lambda m, k=k: m.type == "error"
                and problems.append(f"session {k}: console error: {m.text}"))
        page.on("pageerror", lambda e, k=k: problems.append(f"session {k}: page error: {e}"))
        try:
            page.goto(url, timeout=60000)
            page.wait_for_function(DATA, timeout=60000)
            before, link = page.evaluate(OMEGA_L), page.evaluate(ERR_JL)
            group = page.locator(".bk-input-group",
                                 has=page.locator(".bk-slider-title", has_text="Load inertia error"))
            handle = group.locator(".noUi-handle")
            handle.focus()
            handle.press("ArrowRight")
            page.wait_for_function(NEW, arg=before, timeout=30000)
            after = page.evaluate(OMEGA_L)
            # the update is complete once the page's link carries the new value; then leave the
            # page as a browser does (the websocket closed with a close frame, code 1001)
            page.wait_for_function(f"(old) => ({ERR_JL})() !== old", arg=link, timeout=30000)
            page.goto("about:blank")
            route = [c["value"] for c in context.cookies() if c["name"] == "twomass_route"]
            print(f"   session {k}: a key press on 'Load inertia error' changed omega_L ("
                  f"{len(before)} -> {len(after)} samples, last {before[-1]:.6g} -> {after[-1]:.6g}; "
                  f"route key {route[0][:8] if route else 'none'}...)", flush=True)
        except Exception as exc:
            problems.append(f"session {k}: {type(exc).__name__}: {str(exc).splitlines()[0]}")
        context.close()
        now = served()
        if problems or all(n > m for n, m in zip(now, start)):
            break
    browser.close()
by_app = [n - m for n, m in zip(served(), start)]
print(f"   websockets per app container: {by_app} in {time.perf_counter() - t0:.1f} s", flush=True)
if not all(n > 0 for n in by_app):
    problems.append(f"not every app container served a session through the proxy: {by_app}")
for line in problems:
    print("   PROBLEM", line, flush=True)
sys.exit(1 if problems else 0)
PY
python3 "$WORK/compose_sessions.py" "http://127.0.0.1:$TWOMASS_PROXY_PORT/app" "$SOCK" "${apps[@]}" || { echo "compose check FAILED: sessions through the proxy"; exit 1; }
"${DOCKER[@]}" logs "$proxy" > "$WORK/proxy.log" 2>&1
if grep -E '\[(error|crit|alert|emerg)\]' "$WORK/proxy.log"; then
    echo "compose check FAILED: errors in the proxy's log"; exit 1
fi
# the Dask cluster of the compose file (issue 17): from an app container, a Monte Carlo on the
# scheduler's two workers gives the app container's own local result, sample for sample
"${DOCKER[@]}" exec -i "${apps[0]}" python - <<'PY' || { echo "compose check FAILED: the Dask cluster"; "${COMPOSE[@]}" logs --no-color --tail 20 scheduler worker1 worker2; exit 1; }
import os
from dask.distributed import Client
import twomass as tm
c = Client(os.environ["TWOMASS_DASK_SCHEDULER"], timeout="60s")
c.wait_for_workers(2, timeout=120)
args = (tm.Scenario(), {"err_JL": ("uniform", -0.3, 0.3)}, 2000)
remote = tm.tolerance.monte_carlo(*args, spec={"stable": True, "overshoot": 0.5}, client=c)
local = tm.tolerance.monte_carlo(*args, spec={"stable": True, "overshoot": 0.5})
assert remote.met == local.met, (remote.met, local.met)
print("   Dask cluster: 2 workers; 2,000 samples on the cluster = local:", remote.met)
c.close()
PY
restarts=$("${DOCKER[@]}" inspect -f '{{.RestartCount}}' "${apps[@]}" "$proxy" | xargs)
[ "$restarts" = "0 0 0" ] || { echo "compose check FAILED: restarts $restarts"; exit 1; }
for c in "${apps[@]}"; do
    if "${DOCKER[@]}" logs "$c" 2>&1 | grep -q Traceback; then
        echo "traceback in an app container's log"; "${DOCKER[@]}" logs "$c" 2>&1 | tail -30; exit 1
    fi
done
"${COMPOSE[@]}" down --volumes --remove-orphans --timeout 5 > "$WORK/compose-down.log" 2>&1
COMPOSE_UP=""
left=$("${DOCKER[@]}" ps -aq | wc -l); nets=$("${DOCKER[@]}" network ls -q --filter name="$NAME" | wc -l)
echo "   compose check took $(( $(date +%s) - t0 )) s; after down: $left containers, $nets networks"
[ "$left" = 0 ] && [ "$nets" = 0 ] || { echo "compose down left containers or networks"; exit 1; }
echo "compose check passed"
echo "docker check passed"
