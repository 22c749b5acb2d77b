"""Settings of the service, read from the environment in this one place.

Every knob is an environment variable with the prefix ``ARMOPT_`` (e.g.
``ARMOPT_DATABASE_URL``). The defaults run everything on one machine with no external
server: a SQLite database and an embedded SQLite broker, both under ``./var/``.
"""

from __future__ import annotations

import importlib
from functools import lru_cache
from pathlib import Path

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from solver.support.cachedir import platform_cache_dir
from solver.support.resources import data_dir

__all__ = ["Settings", "get_settings"]

#: The directory of the ``service`` package.
SERVICE_DIR = Path(__file__).resolve().parents[1]
#: The repository root of a checkout (in an installed wheel: site-packages).
ROOT = SERVICE_DIR.parent
#: The static dashboard: ``web/`` of the checkout, or ``service/web`` installed.
WEB_DIR = data_dir(SERVICE_DIR, "web")


class Settings(BaseSettings):
    """All settings of the API, the worker and the migrations.

    Attributes are documented by their ``Field`` descriptions, which ``service/README.md``
    reproduces as a table.
    """

    model_config = SettingsConfigDict(env_prefix="ARMOPT_", extra="ignore", frozen=True)

    database_url: str = Field(
        default="sqlite:///var/armopt.db",
        description="SQLAlchemy URL of the jobs database, e.g. postgresql+psycopg://user@host/db.",
    )
    broker_url: str = Field(
        default="sqla+sqlite:///var/broker.sqlite",
        description="Celery broker URL, e.g. redis://host:6379/0; the default is an embedded "
        "SQLite broker (kombu's SQLAlchemy transport).",
    )
    broker_polling_interval: float = Field(
        default=0.1,
        gt=0,
        le=10,
        description="Seconds between polls of an empty queue on the embedded SQLite broker "
        "(kombu polls once a second by default).",
    )
    warm_up_examples: Path | None = Field(
        default=ROOT / "examples",
        description="Directory of problem specs whose Lagrangians a worker loads from the "
        "kernel cache when it starts, before it takes jobs (the shipped examples); on an empty "
        "cache it compiles them in a background process and takes jobs at once; empty for none.",
    )
    queue: str = Field(
        default="solver", description="Name of the Celery queue the solver tasks use."
    )
    broker_prefix: str = Field(
        default="",
        description="Prefix of every key the broker writes to Redis, so that deployments can "
        "share one Redis database.",
    )
    cache_dir: str | None = Field(
        default_factory=platform_cache_dir,
        description="Directory of the solver's derivation and kernel cache (shared by the "
        "workers of one machine, and by the user's `armopt solve`); default the per-user cache "
        "directory (~/.cache/armopt, or $XDG_CACHE_HOME/armopt); empty for none.",
    )
    soft_time_limit: float = Field(
        default=600.0,
        gt=0,
        description="Seconds after which a solve is interrupted and its job fails.",
    )
    time_limit: float = Field(
        default=660.0,
        gt=0,
        description="Hard limit in seconds: the worker's pool process is killed.",
    )
    max_attempts: int = Field(
        default=3,
        ge=1,
        description="Runs of a job (first run plus re-runs after a lost worker) before it is "
        "marked failed.",
    )
    heartbeat_interval: float = Field(
        default=2.0,
        gt=0,
        description="Seconds between a running job's heartbeats and progress writes (also the "
        "latency of a cancel).",
    )
    heartbeat_timeout: float = Field(
        default=30.0,
        gt=0,
        description="A running job without a heartbeat for this long has lost its worker and "
        "is re-queued (or failed after max_attempts).",
    )
    reap_interval: float = Field(
        default=10.0, gt=0, description="Seconds between the workers' sweeps for lost jobs."
    )
    key_refresh_interval: float = Field(
        default=600.0,
        ge=0,
        description="Seconds between the workers' checks of the fitted search keys (fit, refit "
        "on drift, key the new rows; one rebuild at a time, PostgreSQL only); 0: never.",
    )
    store_retry_timeout: float = Field(
        default=60.0,
        ge=0,
        description="Seconds a worker retries storing a finished solve while the database is "
        "unreachable; after that the job is left to the reaper (re-run).",
    )
    api_workers: int = Field(
        default=1,
        ge=1,
        description="Processes of ``armopt serve`` (uvicorn workers); 2 on a 2-core server "
        "under load (see bench/load.py).",
    )
    worker_concurrency: int = Field(
        default=1, ge=1, description="Solver processes per worker (each single-threaded BLAS)."
    )
    shutdown_timeout: float = Field(
        default=10.0,
        gt=0,
        description="Seconds a stopping worker waits for its running solve before it exits "
        "(the job is then re-run).",
    )
    web_dir: Path | None = Field(
        default=WEB_DIR,
        description="Directory of the static dashboard served at /, if it exists; empty for none.",
    )
    log_level: str = Field(default="info", description="Log level of the API and the worker.")
    log_format: str = Field(
        default="text",
        pattern="^(text|json)$",
        description='"json" for one JSON object per log line (with the job id), else "text".',
    )
    requeue_after: float = Field(
        default=60.0,
        gt=0,
        description="A job still queued this many seconds after its task was published is "
        "published again if the broker lost its message (e.g. a Redis restart).",
    )
    api_tokens: str = Field(
        default="",
        description="Comma-separated bearer tokens allowed to write (submit, cancel, sweeps) "
        "and read; empty: the API is open (then serve binds to loopback only).",
    )
    read_tokens: str = Field(
        default="", description="Comma-separated bearer tokens allowed to read only."
    )
    protect_reads: bool = Field(
        default=False, description="Reads need a token too (when api_tokens is set)."
    )
    allow_open: bool = Field(
        default=False,
        description="Let an API without tokens listen on a non-loopback interface.",
    )
    cors_origins: str = Field(
        default="", description="Comma-separated origins allowed by CORS; empty: CORS off."
    )
    extensions: str = Field(
        default="",
        description="Comma-separated Python modules the API and the workers import when they "
        "start: models, costs and bases registered from outside the package "
        "(docs/extending.md); empty for none.",
    )
    max_body_bytes: int = Field(
        default=1 << 20, ge=1024, description="Largest request body accepted (413 beyond)."
    )
    max_upload_bytes: int = Field(
        default=64 << 20,
        ge=1024,
        description="Largest recording accepted by /v1/movements:upload, streamed to disk "
        "(413 beyond).",
    )
    validation_workers: int = Field(
        default=2,
        ge=1,
        le=64,
        description="Threads of the API that validate submissions (the symbolic derivation "
        "of user Lagrangians), off the request threads.",
    )
    validation_queue: int = Field(
        default=64,
        ge=0,
        description="Submissions waiting for a validation thread at most; beyond, 503 with "
        "Retry-After.",
    )
    validation_timeout: float = Field(
        default=10.0,
        gt=0,
        le=600,
        description="Seconds a submission's validation may take: a derivation stopped by this "
        "budget is a 422 naming the field (docs/hardening.md).",
    )
    retry_after: int = Field(
        default=5,
        ge=1,
        description="Seconds in the Retry-After header of a 503 (database unreachable).",
    )

    @property
    def write_token_set(self) -> frozenset[str]:
        """The tokens of ``api_tokens``."""
        return _split(self.api_tokens)

    @property
    def read_token_set(self) -> frozenset[str]:
        """The tokens that may read: ``api_tokens`` and ``read_tokens``."""
        return _split(self.api_tokens) | _split(self.read_tokens)

    @property
    def cors_origin_list(self) -> list[str]:
        """The origins of ``cors_origins``."""
        return sorted(_split(self.cors_origins))

    def import_extensions(self) -> None:
        """Import the modules of ``extensions``, in their order (their registrations run on
        import; a module imported before is not run again).

        Raises
        ------
        ImportError
            A module cannot be imported; the message names it and the setting.
        """
        for name in (part.strip() for part in self.extensions.split(",")):
            if not name:
                continue
            try:
                importlib.import_module(name)
            except ImportError as exc:
                raise ImportError(f"ARMOPT_EXTENSIONS: cannot import {name!r}: {exc}") from exc

    @field_validator("cache_dir", "web_dir", "warm_up_examples", mode="before")
    @classmethod
    def _empty_is_none(cls, value: object) -> object:
        return None if value == "" else value

    @model_validator(mode="after")
    def _hard_after_soft(self) -> Settings:
        if self.time_limit <= self.soft_time_limit:
            raise ValueError("time_limit must exceed soft_time_limit")
        if self.heartbeat_timeout <= 2 * self.heartbeat_interval:
            raise ValueError("heartbeat_timeout must exceed twice heartbeat_interval")
        return self


def _split(value: str) -> frozenset[str]:
    return frozenset(part.strip() for part in value.split(",") if part.strip())


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings, read from the environment on first use."""
    return Settings()
