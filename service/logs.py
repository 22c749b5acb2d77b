"""Structured logs: every record carries the id of the job it is about.

:data:`job_id` is a context variable set while a worker runs a job (and by the API around
the handling of one job); :class:`JobIdFilter` copies it into each record as ``job_id``
(``-`` outside a job). ``ARMOPT_LOG_FORMAT=json`` writes one JSON object per line
(``ts``, ``level``, ``logger``, ``message``, ``job_id``, ``exc`` if any), the default
``text`` a readable line with ``job=<id>``.
"""

from __future__ import annotations

import contextvars
import json
import logging
from datetime import UTC, datetime

__all__ = [
    "job_id", "JobIdFilter", "JsonFormatter", "TEXT_FORMAT", "configure", "attach", "first_line",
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


def first_line(exc: BaseException) -> str:
    """The first line of an exception's message (a database driver's error spans several)."""
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__
