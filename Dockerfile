# twomass classroom demo: one Panel process per container (scale out behind deploy/nginx.conf).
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
    TWOMASS_SESSION_LIFETIME_MS=15000

WORKDIR /srv/twomass
COPY pyproject.toml constraints.txt README.md ./
COPY twomass ./twomass
COPY app ./app
COPY docs/errata.md ./docs/errata.md
COPY deploy/serve.sh ./deploy/serve.sh
# the project from its own pyproject with the tested constraints; kernels compiled at build time
RUN python -m pip install -c constraints.txt . \
 && NUMBA_CACHE_DIR=/opt/numba-cache python -m twomass.cli warmup \
 && useradd --system --uid 10001 --home /nonexistent --shell /usr/sbin/nologin twomass \
 && chmod -R a-w /srv/twomass \
 && chmod -R a+rX,a-w /opt/numba-cache

USER twomass
EXPOSE 5006
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
  CMD python -c "import os,sys,urllib.request as u; sys.exit(u.urlopen('http://127.0.0.1:%s/liveness' % os.environ.get('TWOMASS_PORT', '5006'), timeout=4).status != 200)"
# origins, session-token expiry (s), threads and unused-session lifetime: see deploy/serve.sh
CMD ["sh", "deploy/serve.sh"]
