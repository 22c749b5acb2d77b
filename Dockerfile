# The armopt service image: API (`armopt serve`), worker (`armopt worker`), migrations
# (`armopt migrate`) from one image; docker-compose.yml runs them against PostgreSQL and Redis.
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
CMD ["armopt", "serve", "--host", "0.0.0.0", "--port", "8000"]
