"""Structured logs: every record carries the id of the job it is about.

:data:`job_id` is a context variable set while a worker runs a job; :class:`JobIdFilter`
copies it into each record as ``job_id`` (``-`` outside a job), unless the record names its
job itself (``extra={"job_id": ...}``, as the API's submission and cancel lines and the
worker's heartbeat thread do). ``ARMOPT_LOG_FORMAT=json`` writes one JSON object per line
(``ts``, ``level``, ``logger``, ``message``, ``job_id``, ``exc`` if any), the default
``text`` a readable line with ``job=<id>``.
"""

from __future__ import annotations

import contextvars
import json
import logging
from datetime import UTC, datetime
from typing import Any

__all__ = [
    "job_id",
    "JobIdFilter",
    "JsonFormatter",
    "TEXT_FORMAT",
    "configure",
    "attach",
    "server_config",
    "first_line",
]

job_id: contextvars.ContextVar[str | None] = contextvars.ContextVar("armopt_job_id", default=None)

TEXT_FORMAT = "%(asctime)s %(levelname)s %(name)s [job=%(job_id)s] %(message)s"


class JobIdFilter(logging.Filter):
    """Adds ``record.job_id`` (the current job, or the one passed with ``extra``)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if not getattr(record, "job_id", None):
            record.job_id = job_id.get() or "-"
        return True


class JsonFormatter(logging.Formatter):
    """One JSON object per record."""

    def format(self, record: logging.LogRecord) -> str:
        entry = {
            "ts": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname.lower(),
            "logger": record.name,
            "message": record.getMessage(),
            "job_id": getattr(record, "job_id", None) or job_id.get(),
            "process": record.process,
        }
        if (
            record.name == "uvicorn.access"
            and isinstance(record.args, tuple)
            and len(record.args) == 5
        ):
            client, method, path, http_version, status = record.args
            entry.update(client=client, method=method, path=path, http=http_version, status=status)
        if record.exc_info:
            entry["exc"] = self.formatException(record.exc_info)
        return json.dumps(entry, default=str)


def _formatter(fmt: str) -> logging.Formatter:
    return JsonFormatter() if fmt == "json" else logging.Formatter(TEXT_FORMAT)


def attach(handler: logging.Handler, fmt: str) -> None:
    """Give ``handler`` the job-id filter and the formatter of ``fmt``."""
    if not any(isinstance(f, JobIdFilter) for f in handler.filters):
        handler.addFilter(JobIdFilter())
    handler.setFormatter(_formatter(fmt))


def configure(level: str, fmt: str) -> None:
    """Log the ``service`` loggers at ``level`` to stderr in format ``fmt`` (idempotent)."""
    logger = logging.getLogger("service")
    logger.setLevel(level.upper())
    for handler in logger.handlers:
        if getattr(handler, "_armopt", False):
            attach(handler, fmt)
            return
    handler = logging.StreamHandler()
    handler._armopt = True  # type: ignore[attr-defined]
    attach(handler, fmt)
    logger.addHandler(handler)
    logger.propagate = False


def server_config(level: str, fmt: str) -> dict[str, Any]:
    """A :func:`logging.config.dictConfig` for ``armopt serve`` (each uvicorn process).

    uvicorn's own and access loggers and the ``service`` loggers, all to stderr in format
    ``fmt`` with the job id; an access record in JSON has ``method``, ``path``, ``status``
    and ``client`` fields.
    """
    formatter: dict[str, Any] = (
        {"()": f"{__name__}.JsonFormatter"} if fmt == "json" else {"format": TEXT_FORMAT}
    )
    logger = {"handlers": ["stderr"], "level": level.upper(), "propagate": False}
    return {
        "version": 1,
        "disable_existing_loggers": False,
        "filters": {"job_id": {"()": f"{__name__}.JobIdFilter"}},
        "formatters": {"armopt": formatter},
        "handlers": {
            "stderr": {
                "class": "logging.StreamHandler",
                "formatter": "armopt",
                "filters": ["job_id"],
                "stream": "ext://sys.stderr",
            }
        },
        "loggers": {name: dict(logger) for name in ("service", "uvicorn", "uvicorn.access")},
    }


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (a database driver's error spans several)."""
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__
