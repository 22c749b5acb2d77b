# Production shape of armopt: the API, two workers, Redis (append-only) and PostgreSQL.
#
#   docker compose up --build -d          # API on http://localhost:8000/ (dashboard, /docs)
#   docker compose up -d --scale worker=4 # more workers on this machine
#
# The one-shot `migrate` service applies the Alembic migrations before the API and the
# workers start; it retries for two minutes while PostgreSQL does not answer yet. To add workers on other machines, run the same image there with the same
# ARMOPT_DATABASE_URL and ARMOPT_BROKER_URL (pointing at this machine's PostgreSQL and Redis)
# and the command `armopt worker` (see service/README.md, "Scaling out").

x-armopt: &armopt
  build: .
  image: armopt:latest
  environment: &armopt-env
    ARMOPT_DATABASE_URL: postgresql+psycopg://armopt:armopt@postgres:5432/armopt
    ARMOPT_BROKER_URL: redis://redis:6379/0
    ARMOPT_CACHE_DIR: /cache
    ARMOPT_LOG_FORMAT: json
  volumes:
    - cache:/cache
  restart: unless-stopped

services:
  migrate:
    <<: *armopt
    command: ["armopt", "migrate", "--wait", "120"]
    restart: on-failure
    depends_on:
      postgres:
        condition: service_healthy

  api:
    <<: *armopt
    command: ["armopt", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *armopt-env
      # Set ARMOPT_API_TOKENS (comma-separated) before publishing the port beyond localhost.
      ARMOPT_API_TOKENS: ${ARMOPT_API_TOKENS:-}
      ARMOPT_ALLOW_OPEN: "true"
      ARMOPT_API_WORKERS: "2"
    ports:
      - "127.0.0.1:8000:8000"
    depends_on: &after-migrate
      migrate:
        condition: service_completed_successfully
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/readyz')"]
      interval: 10s
      timeout: 5s
      retries: 5

  worker:
    <<: *armopt
    command: ["armopt", "worker"]
    environment:
      <<: *armopt-env
      ARMOPT_WORKER_CONCURRENCY: "1"
    deploy:
      replicas: 2
    # A stopping worker finishes or re-queues its solve (ARMOPT_SHUTDOWN_TIMEOUT, 10 s).
    stop_grace_period: 30s
    depends_on: *after-migrate

  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis:/data
    restart: unless-stopped
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: armopt
      POSTGRES_PASSWORD: armopt
      POSTGRES_DB: armopt
    volumes:
      - pgdata:/var/lib/postgresql/data
    restart: unless-stopped
    healthcheck:
      # Over TCP (-h): the image's first-start init server listens on the socket only, so a
      # socket check can pass before PostgreSQL accepts the connections of the other services.
      test: ["CMD-SHELL", "pg_isready -h 127.0.0.1 -p 5432 -U armopt -d armopt"]
      interval: 5s
      timeout: 3s
      retries: 10

volumes:
  pgdata:
  redis:
  cache:
