# Two app containers behind nginx (sticky sessions, websockets), and a Dask scheduler with two workers
# from the same image for the Tolerances tab's Monte Carlo (issue 17): docker compose -f deploy/docker-compose.yml up
# Open http://localhost:8080/app (TWOMASS_PROXY_PORT=8081 docker compose ... publishes another port).
# The proxy renders deploy/nginx.conf.template with deploy/nginx.sh at start, as deploy/cluster.sh does
# on loopback. To scale out, add app3, app4 ... here and to the proxy's TWOMASS_UPSTREAMS.
services:
  app1: &app
    build: ..
    image: twomass:latest
    environment:
      TWOMASS_ORIGINS: "localhost:${TWOMASS_PROXY_PORT:-8080},127.0.0.1:${TWOMASS_PROXY_PORT:-8080}"
      TWOMASS_DASK_SCHEDULER: "tcp://scheduler:8786"
    read_only: true
    tmpfs: [/tmp]
    restart: unless-stopped
  app2: *app
  # the Monte Carlo's cluster: `dask scheduler` and `dask worker` of the same image (twomass is
  # installed with its cluster extra there); one thread per worker, numba on that one core
  scheduler:
    image: twomass:latest
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    read_only: true
    tmpfs: [/tmp]
    healthcheck: {disable: true}
    restart: unless-stopped
  worker1: &worker
    image: twomass:latest
    # the kernels compiled at build time, copied to the writable cache as deploy/serve.sh does
    command: ["sh", "-c", "mkdir -p \"$$NUMBA_CACHE_DIR\" && cp -R \"$$TWOMASS_NUMBA_CACHE_SEED/.\"
              \"$$NUMBA_CACHE_DIR/\" && exec dask worker tcp://scheduler:8786 --nthreads 1
              --nworkers 1 --no-dashboard --local-directory /tmp/dask"]
    environment:
      NUMBA_NUM_THREADS: "1"
    read_only: true
    tmpfs: [/tmp]
    healthcheck: {disable: true}
    depends_on: [scheduler]
    restart: unless-stopped
  worker2: *worker
  proxy:
    image: nginx:stable
    command: ["sh", "/etc/twomass/nginx.sh", "run"]
    environment:
      TWOMASS_UPSTREAMS: "app1:5006 app2:5006"
      TWOMASS_PROXY_LISTEN: "8080"
      TWOMASS_PROXY_PREFIX: /tmp/nginx
      TWOMASS_PROXY_ERROR_LOG: stderr
    ports: ["${TWOMASS_PROXY_PORT:-8080}:8080"]
    volumes:
      - ./nginx.sh:/etc/twomass/nginx.sh:ro
      - ./nginx.conf.template:/etc/twomass/nginx.conf.template:ro
    read_only: true
    tmpfs: [/tmp]
    depends_on: [app1, app2]
    restart: unless-stopped
