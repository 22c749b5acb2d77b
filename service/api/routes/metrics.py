"""``GET /metrics``: Prometheus text format, computed from the jobs table at scrape time.

The figures come from SQL (and the broker), not from in-process counters, so every API
process reports the same numbers however many API and worker processes run:

- ``armopt_jobs{state=...}``: jobs by state (gauge);
- ``armopt_solve_seconds``: histogram of ``finished_at - started_at`` of the finished runs
  (succeeded or failed), by final state;
- ``armopt_queue_depth``: queued jobs in the table; ``armopt_broker_queue_messages``:
  messages waiting in the broker's queue (-1 if the broker does not answer);
- ``armopt_jobs_attempts_total``: runs started over all jobs (re-runs after lost workers
  included).
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request, Response
from prometheus_client import CONTENT_TYPE_LATEST
from prometheus_client.core import (
    CollectorRegistry,
    CounterMetricFamily,
    GaugeMetricFamily,
    HistogramMetricFamily,
)
from prometheus_client.exposition import generate_latest
from sqlalchemy import case, func, literal, select

from service.core.db import session_scope
from service.core.tables import Job, JobState
from service.worker.tasks import broker_queue_length

__all__ = ["router", "SOLVE_BUCKETS"]

router = APIRouter(tags=["metrics"])

#: Upper bounds (seconds) of the solve-time histogram.
SOLVE_BUCKETS = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 60.0, 120.0, 300.0, 600.0)


def _seconds(dialect: str) -> Any:
    if dialect == "postgresql":
        return func.extract("epoch", Job.finished_at - Job.started_at)
    return (func.julianday(Job.finished_at) - func.julianday(Job.started_at)) * 86400.0


class _Collector:
    def __init__(self, request: Request) -> None:
        self.settings = request.app.state.settings
        self.celery = request.app.state.celery

    def collect(self) -> Any:
        with session_scope(self.settings.database_url) as session:
            counts = dict(
                session.execute(select(Job.state, func.count()).group_by(Job.state)).all()
            )
            attempts = session.scalar(select(func.coalesce(func.sum(Job.attempts), 0)))
            seconds = _seconds(session.get_bind().dialect.name)
            columns = [func.sum(case((seconds <= bound, 1), else_=0)) for bound in SOLVE_BUCKETS]
            rows = session.execute(
                select(
                    Job.state,
                    func.count(),
                    func.coalesce(func.sum(seconds), literal(0.0)),
                    *columns,
                )
                .where(
                    Job.state.in_([JobState.succeeded.value, JobState.failed.value]),
                    Job.started_at.is_not(None),
                    Job.finished_at.is_not(None),
                    Job.result_reused.is_(False),
                )
                .group_by(Job.state)
            ).all()
        jobs = GaugeMetricFamily("armopt_jobs", "Jobs by state.", labels=["state"])
        for state in JobState:
            jobs.add_metric([state.value], float(counts.get(state.value, 0)))
        yield jobs
        yield CounterMetricFamily(
            "armopt_jobs_attempts", "Runs started over all jobs.", value=float(attempts or 0)
        )
        histogram = HistogramMetricFamily(
            "armopt_solve_seconds", "Wall time of finished runs.", labels=["state"]
        )
        for state, count, total, *cumulative in rows:
            buckets = [
                (f"{b:g}", float(c or 0)) for b, c in zip(SOLVE_BUCKETS, cumulative, strict=True)
            ]
            buckets.append(("+Inf", float(count)))
            histogram.add_metric([state], buckets, float(total or 0.0))
        yield histogram
        yield GaugeMetricFamily(
            "armopt_queue_depth",
            "Jobs queued in the jobs table.",
            value=float(counts.get(JobState.queued.value, 0)),
        )
        depth = broker_queue_length(self.celery, self.settings)
        yield GaugeMetricFamily(
            "armopt_broker_queue_messages",
            "Messages waiting in the broker's solver queue (-1: broker unreachable).",
            value=float(-1 if depth is None else depth),
        )


@router.get(
    "/metrics",
    summary="Prometheus metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
)
def metrics(request: Request) -> Response:
    """Jobs by state, solve-time histogram and queue depth, in Prometheus text format."""
    registry = CollectorRegistry(auto_describe=False)
    registry.register(_Collector(request))
    return Response(generate_latest(registry), media_type=CONTENT_TYPE_LATEST)
