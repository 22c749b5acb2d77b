# The armopt service image: API (`armopt serve`), worker (`armopt worker`), migrations
# (`armopt migrate`) from one image; docker-compose.yml runs them against PostgreSQL and Redis.
# The default command (`armopt run`) is all of them in one container, on SQLite.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ARMOPT_CACHE_DIR=/cache

WORKDIR /app

# Dependencies first (a layer that survives source edits), then the source.
COPY pyproject.toml README.md ./
RUN mkdir -p solver service \
    && touch solver/__init__.py service/__init__.py \
    && pip install '.[service]' \
    && pip uninstall -y armopt \
    && rm -rf solver service build *.egg-info

COPY . .
# A normal install: migrations, dashboard and examples are package data (pyproject.toml).
RUN pip install --no-deps . \
    && useradd --create-home --uid 1000 armopt \
    && mkdir -p /cache /app/var \
    && chown armopt /cache /app/var

USER armopt
EXPOSE 8000
# Inside a container 0.0.0.0 is the only useful address; what is reachable is decided by
# `docker run -p` (publish on 127.0.0.1, or set ARMOPT_API_TOKENS for anything wider).
ENV ARMOPT_ALLOW_OPEN=true
# A plain `docker run -p 127.0.0.1:8000:8000 armopt` migrates an SQLite database in /app/var
# and runs the API and one worker (embedded broker); docker-compose.yml runs `armopt serve`,
# `armopt worker` and `armopt migrate` instead, against PostgreSQL and Redis.
CMD ["armopt", "run", "--host", "0.0.0.0", "--port", "8000"]
