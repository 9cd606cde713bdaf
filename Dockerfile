# twomass classroom demo: one Panel process per container (scale out behind nginx: deploy/docker-compose.yml).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    NUMBA_CACHE_DIR=/tmp/numba-cache \
    TWOMASS_NUMBA_CACHE_SEED=/opt/numba-cache \
    TWOMASS_PORT=5006 \
    TWOMASS_ORIGINS=localhost:5006,127.0.0.1:5006 \
    TWOMASS_TOKEN_EXPIRY=300 \
    TWOMASS_THREADS= \
    TWOMASS_SESSION_LIFETIME_MS=15000 \
    NUMBA_THREADING_LAYER=threadsafe

# numba's threading layer (issue 12): with pip packages only, this base gets `workqueue`, which is
# not thread-safe -- two sessions computing maps at once aborted the server (exit 134). Debian's
# libgomp1 (one ~300 KB library from the Debian mirror) gives the thread-safe `omp` layer: the numba
# wheel's omppool links libgomp.so.1.0.0 from the system library path, nothing to configure. The
# PyPI `tbb` wheel works too, but it is bigger (tbb 2023.2 + tcmlib: ~30 MB of libraries) and puts
# libtbb.so.12 in <prefix>/lib, which numba finds only after `ldconfig` or with LD_LIBRARY_PATH
# (tried: "Intel TBB is required" until then). NUMBA_THREADING_LAYER=threadsafe (above) makes
# numba refuse `workqueue`: without a thread-safe layer the build's warmup fails instead of shipping
# an image that serializes every batch. GNU OpenMP is not fork-safe: one process per container (no
# --num-procs), as deploy/serve.sh does. The server logs "numba threading layer: omp" at start.
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/twomass
COPY pyproject.toml constraints.txt README.md ./
COPY twomass ./twomass
COPY app ./app
COPY docs/errata.md ./docs/errata.md
COPY deploy/serve.sh ./deploy/serve.sh
# the project from its own pyproject with the tested constraints, with its cluster extra (the compose
# file's Dask scheduler and workers run this image); kernels compiled at build time,
# from / so that numba caches the installed package's kernels (the ones the server imports)
RUN python -m pip install -c constraints.txt ".[cluster]" \
 && cd / && NUMBA_CACHE_DIR=/opt/numba-cache python -m twomass.cli warmup && cd /srv/twomass \
 && useradd --system --uid 10001 --home /nonexistent --shell /usr/sbin/nologin twomass \
 && chmod -R a-w /srv/twomass \
 && chmod -R a+rX,a-w /opt/numba-cache

USER twomass
EXPOSE 5006
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
  CMD python -c "import os,sys,urllib.request as u; sys.exit(u.urlopen('http://127.0.0.1:%s/liveness' % os.environ.get('TWOMASS_PORT', '5006'), timeout=4).status != 200)"
# origins, session-token expiry (s), threads and unused-session lifetime: see deploy/serve.sh
CMD ["sh", "deploy/serve.sh"]
