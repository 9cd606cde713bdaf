#!/usr/bin/env bash
# Build the image, run it, wait for healthy, fetch /app and drive one browser check; then remove
# everything this script started -- also on failure. A private Docker engine (own socket, data and
# exec roots, no bridge, no iptables) is started so that any other engine on the machine is left
# alone; the build and the container use the host network on a free loopback port.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
WORK=$(mktemp -d /tmp/twomass-docker.XXXXXX)
SOCK="unix://$WORK/docker.sock"
DOCKER=(docker -H "$SOCK")
IMAGE=twomass:check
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

echo "== docker build"
t0=$(date +%s)
"${DOCKER[@]}" build --network host -t "$IMAGE" "$ROOT" > "$WORK/build.log" 2>&1 || { tail -30 "$WORK/build.log"; exit 1; }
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
if "${DOCKER[@]}" logs "$NAME" 2>&1 | grep -q Traceback; then
    echo "traceback in the container log"; "${DOCKER[@]}" logs "$NAME" 2>&1 | tail -30; exit 1
fi
echo "docker check passed"
