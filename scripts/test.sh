#!/usr/bin/env bash
# Install twomass with its test dependencies (and Debian's chromium for the browser tests), then run every test.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ "$(id -u)" = 0 ] && ! command -v chromium >/dev/null 2>&1; then
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null
fi
python3 -m pip install -q -c constraints.txt -e ".[test]"
python3 -m pytest -q
