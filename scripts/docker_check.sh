#!/usr/bin/env bash
# Build the image, run it, wait for healthy, fetch /app and drive one browser check; then, while
# browser sessions are open, compute robustness maps in them and in a second process inside the
# container, several at once, and check that numba's threading layer is a thread-safe one (not
# `workqueue`, issue 12), that the server logged it once, and that it still answers and stays
# healthy. Finally remove everything this script started -- also on failure. A private Docker
# engine (own socket, data and exec roots, no bridge, no iptables) is started so that any other
# engine on the machine is left alone; the build and the container use the host network on a free
# loopback port.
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

cleanup() {
    status=$?
    set +e
    if [ "$status" != 0 ] && [ -n "$DOCKERD_PID" ]; then
        echo "== failed ($status): container log"; "${DOCKER[@]}" logs "$NAME" 2>&1 | tail -40
    fi
    if [ -n "$DOCKERD_PID" ]; then
        "${DOCKER[@]}" rm -f "$NAME" >/dev/null 2>&1
        "${DOCKER[@]}" rmi -f "$IMAGE" python:3.11-slim >/dev/null 2>&1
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

if ! command -v dockerd >/dev/null || ! command -v debootstrap >/dev/null; then
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends docker.io debootstrap >/dev/null
fi

echo "== private docker engine in $WORK"
dockerd --data-root "$WORK/data" --exec-root "$WORK/exec" --pidfile "$WORK/dockerd.pid" \
    -H "$SOCK" --storage-driver=vfs --bridge=none --iptables=false --ip-forward=false \
    --ip-masq=false > "$WORK/dockerd.log" 2>&1 &
DOCKERD_PID=$!
for _ in $(seq 100); do "${DOCKER[@]}" info >/dev/null 2>&1 && break; sleep 0.3; done
"${DOCKER[@]}" info >/dev/null

echo "== local stand-in for python:3.11-slim (no public registry is reachable)"
MIRROR=$(awk '/^URIs:/{print $2; exit}' /etc/apt/sources.list.d/debian.sources 2>/dev/null || true)
debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates,curl \
    bookworm "$WORK/rootfs" ${MIRROR:+"$MIRROR"} > "$WORK/debootstrap.log" 2>&1
cp /usr/local/share/ca-certificates/*.crt "$WORK/rootfs/usr/local/share/ca-certificates/" 2>/dev/null || true
chroot "$WORK/rootfs" update-ca-certificates >/dev/null 2>&1
ln -sf /usr/bin/python3 "$WORK/rootfs/usr/local/bin/python"
ln -sf /usr/bin/pip3 "$WORK/rootfs/usr/local/bin/pip"
tar -C "$WORK/rootfs" -c . | "${DOCKER[@]}" import -c 'ENV PIP_BREAK_SYSTEM_PACKAGES=1' \
    -c 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' - python:3.11-slim >/dev/null
rm -rf "$WORK/rootfs"

echo "== docker build ($DOCKERFILE)"
t0=$(date +%s)
"${DOCKER[@]}" build --network host -f "$DOCKERFILE" -t "$IMAGE" "$ROOT" > "$WORK/build.log" 2>&1 \
    || { tail -30 "$WORK/build.log"; exit 1; }
echo "   built in $(( $(date +%s) - t0 )) s"

PORT=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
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
        page.locator("select").filter(has_text="IAE").first.select_option(label="IAE")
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
echo "docker check passed"
