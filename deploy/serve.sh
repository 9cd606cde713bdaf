#!/bin/sh
# Start one twomass Panel process, configured by the environment (used by the Dockerfile and by
# deploy/cluster.sh). Defaults work for `docker run -p 5006:5006` opened at localhost:5006.
#   TWOMASS_PORT                 port to listen on                        (5006)
#   TWOMASS_ADDRESS              address to bind                          (0.0.0.0)
#   TWOMASS_ORIGINS              comma-separated allowed websocket origins (localhost:5006,127.0.0.1:5006)
#                                never '*': list the public host name(s) of the proxy instead
#   TWOMASS_TOKEN_EXPIRY         session-token expiry, seconds            (300)
#   TWOMASS_THREADS              Panel thread pool size; empty = none      ()
#   TWOMASS_SESSION_LIFETIME_MS  unused-session lifetime, ms              (15000)
#   TWOMASS_CHECK_SESSIONS_MS    how often unused sessions are looked for, ms (17000)
#   PYTHONMALLOC                 Python's allocator                       (malloc)
#   MALLOC_ARENA_MAX             glibc malloc arenas                      (2)
# A long-running server gives memory back after sessions end: Python objects come from glibc
# malloc, which the app trims when a session ends, not from pymalloc arenas (freed only when
# wholly empty); updates cost a little more CPU. Measured figures: benchmarks/RESULTS.md.
export PYTHONMALLOC="${PYTHONMALLOC:-malloc}" MALLOC_ARENA_MAX="${MALLOC_ARENA_MAX:-2}"
set -eu
# kernels compiled at image build sit in a read-only seed; numba wants a writable cache dir (the
# copy keeps the seed's read-only modes: without u+w numba finds no writable cache and compiles
# every kernel again at start)
if [ -n "${TWOMASS_NUMBA_CACHE_SEED:-}" ] && [ -d "$TWOMASS_NUMBA_CACHE_SEED" ] && [ -n "${NUMBA_CACHE_DIR:-}" ]; then
    mkdir -p "$NUMBA_CACHE_DIR" && cp -R "$TWOMASS_NUMBA_CACHE_SEED/." "$NUMBA_CACHE_DIR/" \
        && chmod -R u+w "$NUMBA_CACHE_DIR"
fi
port="${TWOMASS_PORT:-5006}"
origins="${TWOMASS_ORIGINS:-localhost:${port},127.0.0.1:${port}}"
case ",$origins," in *",*,"*) echo "refusing TWOMASS_ORIGINS='*': name the allowed hosts" >&2; exit 2;; esac
set -- panel serve app/ --address "${TWOMASS_ADDRESS:-0.0.0.0}" --port "$port" --liveness --warm \
    --session-token-expiration "${TWOMASS_TOKEN_EXPIRY:-300}" \
    --unused-session-lifetime "${TWOMASS_SESSION_LIFETIME_MS:-15000}" \
    --check-unused-sessions "${TWOMASS_CHECK_SESSIONS_MS:-17000}"
old_ifs=$IFS; IFS=,
for o in $origins; do set -- "$@" --allow-websocket-origin="$o"; done
IFS=$old_ifs
if [ -n "${TWOMASS_THREADS:-}" ]; then set -- "$@" --num-threads "$TWOMASS_THREADS"; fi
exec "$@"
