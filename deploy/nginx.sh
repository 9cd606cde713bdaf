#!/bin/sh
# The one nginx configuration (deploy/nginx.conf.template), rendered for the place it runs:
# deploy/cluster.sh (loopback processes) and the compose proxy (deploy/docker-compose.yml) both
# call this script, with their own environment.
#   deploy/nginx.sh render   -> the configuration on stdout
#   deploy/nginx.sh check    -> render into $TWOMASS_PROXY_PREFIX/nginx.conf and run `nginx -t` on it
#   deploy/nginx.sh run      -> render into $TWOMASS_PROXY_PREFIX/nginx.conf and exec nginx in the
#                               foreground (the compose proxy's command)
#   TWOMASS_UPSTREAMS        the app processes, "host:port host:port ..."          (required)
#   TWOMASS_PROXY_LISTEN     what nginx listens on, "port" or "address:port"      (8080)
#   TWOMASS_PROXY_PREFIX     directory for the pid file, temp files and rendered file (/tmp/nginx)
#   TWOMASS_PROXY_ERROR_LOG  error log: a file or "stderr"          ($TWOMASS_PROXY_PREFIX/error.log)
#   TWOMASS_PROXY_TEMPLATE   the template                (nginx.conf.template next to this script)
# POSIX sh and awk only: it runs in nginx:stable as well as on the host.
set -eu
cmd=${1:-render}
upstreams=${TWOMASS_UPSTREAMS:?TWOMASS_UPSTREAMS: one or more host:port of the app processes}
listen=${TWOMASS_PROXY_LISTEN:-8080}
prefix=${TWOMASS_PROXY_PREFIX:-/tmp/nginx}
error_log=${TWOMASS_PROXY_ERROR_LOG:-$prefix/error.log}
template=${TWOMASS_PROXY_TEMPLATE:-$(dirname "$0")/nginx.conf.template}

# values go into the configuration as they are: refuse what could break out of a directive
for v in $upstreams $listen; do
    case "$v" in *[!A-Za-z0-9.:_-]*|"") echo "nginx.sh: refusing '$v' (host:port or port)" >&2; exit 2;; esac
done
for v in "$prefix" "$error_log"; do
    [ "$v" = stderr ] && [ "$v" = "$error_log" ] && continue
    case "$v" in /*) ;; *) echo "nginx.sh: '$v' must be an absolute path" >&2; exit 2;; esac
    case "$v" in *[!A-Za-z0-9./_+-]*) echo "nginx.sh: refusing path '$v'" >&2; exit 2;; esac
done

render() {
    awk -v listen="$listen" -v prefix="$prefix" -v error_log="$error_log" -v ups="$upstreams" '
        /@UPSTREAMS@/ {
            indent = $0; sub(/[^ ].*/, "", indent)
            n = split(ups, u, " ")
            for (i = 1; i <= n; i++) print indent "server " u[i] ";"
            next
        }
        { gsub(/@LISTEN@/, listen); gsub(/@ERROR_LOG@/, error_log); gsub(/@PREFIX@/, prefix); print }
        /@[A-Z_]+@/ { bad = 1 }
        END { exit bad }' "$template" \
        || { echo "nginx.sh: $template has a placeholder this script does not fill" >&2; exit 2; }
}

case "$cmd" in
render) render ;;
check|run)
    mkdir -p "$prefix/tmp"
    render > "$prefix/nginx.conf"
    if [ "$cmd" = check ]; then
        exec nginx -t -q -e "$error_log" -p "$prefix" -c "$prefix/nginx.conf"
    fi
    exec nginx -e "$error_log" -p "$prefix" -c "$prefix/nginx.conf" -g 'daemon off;'
    ;;
*) echo "usage: $0 render|check|run (configured by the environment, see the header)" >&2; exit 2 ;;
esac
