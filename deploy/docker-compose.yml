# Two app containers behind nginx (sticky sessions, websockets): docker compose -f deploy/docker-compose.yml up
# Open http://localhost:8080/app (TWOMASS_PROXY_PORT=8081 docker compose ... publishes another port).
# The proxy renders deploy/nginx.conf.template with deploy/nginx.sh at start, as deploy/cluster.sh does
# on loopback. To scale out, add app3, app4 ... here and to the proxy's TWOMASS_UPSTREAMS.
services:
  app1: &app
    build: ..
    image: twomass:latest
    environment:
      TWOMASS_ORIGINS: "localhost:${TWOMASS_PROXY_PORT:-8080},127.0.0.1:${TWOMASS_PROXY_PORT:-8080}"
    read_only: true
    tmpfs: [/tmp]
    restart: unless-stopped
  app2: *app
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
