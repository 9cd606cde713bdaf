#!/usr/bin/env bash
# Non-container scale-out on loopback: nginx (Debian's) in front of N `panel serve` processes.
#   deploy/cluster.sh start DIR N PROXY_PORT   -> prints the proxy URL; state and logs in DIR
#   deploy/cluster.sh stop DIR                 -> stops everything started with that DIR
set -euo pipefail
cd "$(dirname "$0")/.."
cmd=${1:?start|stop}; dir=${2:?state dir}
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
case "$cmd" in
start)
    n=${3:-2}; proxy=${4:-$(free_port)}
    command -v nginx >/dev/null || { apt-get update -qq; DEBIAN_FRONTEND=noninteractive apt-get install -y -qq nginx-light >/dev/null || apt-get install -y -qq nginx >/dev/null; }
    mkdir -p "$dir/tmp"; dir=$(cd "$dir" && pwd)
    ups=""
    for i in $(seq "$n"); do
        port=$(free_port)
        # serve.sh execs panel, so the recorded pid is the server's own
        TWOMASS_PORT=$port TWOMASS_ADDRESS=127.0.0.1 \
        TWOMASS_ORIGINS="127.0.0.1:$proxy,localhost:$proxy,127.0.0.1:$port" \
        TWOMASS_SESSION_LIFETIME_MS=${TWOMASS_SESSION_LIFETIME_MS:-15000} \
        TWOMASS_CHECK_SESSIONS_MS=${TWOMASS_CHECK_SESSIONS_MS:-17000} \
            sh deploy/serve.sh > "$dir/app$i.log" 2>&1 &
        echo $! >> "$dir/app.pids"
        echo "$port" >> "$dir/app.ports"
        ups="$ups 127.0.0.1:$port"
    done
    # the same template and renderer as the compose proxy's (deploy/nginx.sh)
    TWOMASS_UPSTREAMS="$ups" TWOMASS_PROXY_LISTEN="127.0.0.1:$proxy" TWOMASS_PROXY_PREFIX="$dir" \
        sh deploy/nginx.sh render > "$dir/nginx.conf"
    for port in $(cat "$dir/app.ports"); do
        for _ in $(seq 300); do curl -sf -o /dev/null "http://127.0.0.1:$port/liveness" && break; sleep 0.2; done
    done
    nginx -c "$dir/nginx.conf" -p "$dir" -g 'daemon on;'
    echo "http://127.0.0.1:$proxy"
    ;;
stop)
    [ -f "$dir/nginx.pid" ] && kill "$(cat "$dir/nginx.pid")" 2>/dev/null || true
    if [ -f "$dir/app.pids" ]; then
        for pid in $(cat "$dir/app.pids"); do kill "$pid" 2>/dev/null || true; done
        for pid in $(cat "$dir/app.pids"); do
            for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.2; done
            kill -9 "$pid" 2>/dev/null || true
        done
    fi
    rm -f "$dir/app.pids" "$dir/app.ports"
    ;;
*) echo "usage: $0 start DIR N PORT | stop DIR" >&2; exit 2 ;;
esac
