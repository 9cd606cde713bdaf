#!/usr/bin/env bash
# Install twomass with its test dependencies and the cluster extra (Dask, xarray: the tolerance
# tests start a LocalCluster), and Debian's chromium for the browser tests, then run
# every test (tests/test_docker.py builds and checks the Docker image and the compose stack: needs
# root for its private Docker engine; scripts/docker_check.sh installs docker.io, debootstrap and
# docker-compose from apt where they are missing; TWOMASS_SKIP_DOCKER=1 leaves it out).
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ]; then
    missing=""
    command -v chromium >/dev/null 2>&1 || missing="$missing chromium"
    command -v nginx >/dev/null 2>&1 || missing="$missing nginx-light"
    if [ -n "$missing" ]; then
        apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $missing >/dev/null
    fi
fi
python3 -m pip install -q -c constraints.txt -e ".[test,cluster]"
python3 -m twomass.cli warmup
# three workers on two cores: the browser, server and Docker tests mostly wait on other
# processes; each file stays on one worker (its served app and browser are started once), in
# file order, so the Docker check (first) runs beside the rest (benchmarks/RESULTS.md)
python3 -m pytest -q -n 3 --dist loadfile --no-loadscope-reorder
