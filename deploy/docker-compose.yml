# Two app containers behind nginx (sticky sessions, websockets): docker compose -f deploy/docker-compose.yml up
# Open http://localhost:8080/app. Add app3, app4 ... here and in nginx-compose.conf to scale out.
services:
  app1: &app
    build: ..
    image: twomass:latest
    environment:
      TWOMASS_ORIGINS: "localhost:8080,127.0.0.1:8080"
    read_only: true
    tmpfs: [/tmp]
    restart: unless-stopped
  app2: *app
  proxy:
    image: nginx:stable
    ports: ["8080:8080"]
    volumes: ["./nginx-compose.conf:/etc/nginx/nginx.conf:ro"]
    depends_on: [app1, app2]
    restart: unless-stopped
