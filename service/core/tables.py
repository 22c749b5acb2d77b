"""ORM tables: ``jobs`` (the source of truth), ``results`` and ``features``; measured
``movements`` and their ``movement_features``.

A job is one submission; a result is one computed solution, which several jobs may share
(identical specs reuse it). The features of a result are its coefficient vectors, each
with the basis signature they can be compared within (docs/design.md section 5).
"""

from __future__ import annotations

import enum
import re
import uuid
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    Boolean,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    String,
    Text,
    TypeDecorator,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship

__all__ = [
    "Base",
    "JobState",
    "Job",
    "Result",
    "Feature",
    "SearchProjection",
    "Sweep",
    "SweepPoint",
    "Movement",
    "MovementFeature",
    "POSTGRES_ONLY",
    "include_object",
    "utcnow",
    "new_id",
]


def utcnow() -> datetime:
    """The current time, timezone-aware UTC."""
    return datetime.now(UTC)


def new_id() -> str:
    """A new random identifier (UUID4, 36 characters)."""
    return str(uuid.uuid4())


class UTCDateTime(TypeDecorator[datetime]):
    """A timestamp stored as naive UTC and always returned timezone-aware.

    SQLite has no time zones; storing naive UTC everywhere keeps comparisons in SQL
    (e.g. stale heartbeats) correct on both databases.
    """

    impl = DateTime
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given; use service.core.tables.utcnow()")
        return value.astimezone(UTC).replace(tzinfo=None)

    def process_result_value(self, value: datetime | None, dialect: Dialect) -> datetime | None:
        return None if value is None else value.replace(tzinfo=UTC)


class JobState(enum.StrEnum):
    """Life cycle of a job: ``queued -> running -> succeeded | failed | cancelled``."""

    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def terminal(self) -> bool:
        """Whether the job is finished."""
        return self in (JobState.succeeded, JobState.failed, JobState.cancelled)


class Base(DeclarativeBase):
    """Declarative base of the service's tables."""


class Job(Base):
    """One submitted problem and its progress through the queue."""

    __tablename__ = "jobs"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    spec_hash: Mapped[str] = mapped_column(String(64), index=True)
    solver_version: Mapped[str] = mapped_column(String(40))
    label: Mapped[str] = mapped_column(String(200), default="")
    model: Mapped[str] = mapped_column(String(40))
    cost: Mapped[str] = mapped_column(String(40))
    fresh: Mapped[bool] = mapped_column(Boolean, default=False)
    idempotency_key: Mapped[str | None] = mapped_column(String(200), unique=True)
    request_hash: Mapped[str] = mapped_column(String(64))
    state: Mapped[str] = mapped_column(String(16), default=JobState.queued.value)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    claim_token: Mapped[str | None] = mapped_column(String(36))
    worker: Mapped[str | None] = mapped_column(String(200))
    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    result_id: Mapped[str | None] = mapped_column(ForeignKey("results.id"))
    result_reused: Mapped[bool] = mapped_column(Boolean, default=False)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    enqueued_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    started_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    #: The spec hash while this job is the one that solves it (unique), else NULL.
    solve_claim: Mapped[str | None] = mapped_column(String(64))
    #: The job whose solve of the same spec this queued job waits for, else NULL.
    follows: Mapped[str | None] = mapped_column(String(36))

    result: Mapped[Result | None] = relationship(lazy="raise")

    __table_args__ = (
        CheckConstraint(
            "state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')",
            name="ck_jobs_state",
        ),
        Index("ix_jobs_created", "created_at", "id"),
        Index("ix_jobs_state", "state", "heartbeat_at"),
        Index("ux_jobs_solve_claim", "solve_claim", unique=True),
        Index("ix_jobs_follows", "follows"),
    )


class Result(Base):
    """One computed solution: the solver's full result document plus its key figures."""

    __tablename__ = "results"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    spec_hash: Mapped[str] = mapped_column(String(64))
    solver_version: Mapped[str] = mapped_column(String(40))
    success: Mapped[bool] = mapped_column(Boolean)
    status: Mapped[str] = mapped_column(String(40))
    message: Mapped[str] = mapped_column(Text, default="")
    cost: Mapped[float | None] = mapped_column(Float)
    emax: Mapped[float | None] = mapped_column(Float)
    residuals: Mapped[dict[str, Any]] = mapped_column(JSON)
    timings: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: Loaded only where asked (``undefer``): a job's poll never parses the trajectory.
    document: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True, deferred_raiseload=True)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    __table_args__ = (Index("ix_results_reuse", "spec_hash", "success"),)


class Feature(Base):
    """A coefficient vector of a result, for nearest-movement search.

    ``signature`` (basis, m, number of coordinates, layout version) names the space the
    vector lives in; only vectors of one signature are compared, on the leading
    coefficients they have in common (``order`` is the vector's expansion order).
    """

    __tablename__ = "features"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    result_id: Mapped[str] = mapped_column(ForeignKey("results.id", ondelete="CASCADE"))
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))
    signature: Mapped[str] = mapped_column(String(100))
    order: Mapped[int] = mapped_column("expansion_order", Integer)
    vector: Mapped[list[float]] = mapped_column(JSON)
    boundary: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    #: Start then end positions of the movement (joint values, or hand x-y for a hand path),
    #: flat: the boundary values the search filters on (they are not in the coefficients).
    endpoints: Mapped[list[float] | None] = mapped_column(JSON)
    #: The job's label, model and cost type (the search filters, kept with the vector so
    #: that PostgreSQL filters inside the KNN index).
    label: Mapped[str] = mapped_column(String(200), default="")
    model: Mapped[str] = mapped_column(String(40), default="")
    cost_type: Mapped[str] = mapped_column(String(40), default="")
    #: Version of the :class:`SearchProjection` of the PostgreSQL ``knn_key`` (0: the
    #: leading coefficients; written with the row by ``service.domain.search_keys.store_features``,
    #: or by the trigger on insert).
    key_version: Mapped[int] = mapped_column(Integer, default=0, server_default="0")

    __table_args__ = (Index("ix_features_signature", "signature", "kind"),)


class SearchProjection(Base):
    """A data-adapted orthonormal key of one signature and kind (``service.domain.search_keys``).

    ``components`` (``KEY_SIZE`` rows, orthonormal) are the leading principal components of
    the stored vectors' leading coefficients up to ``prefix_order`` (centred by ``mean``);
    the key of a vector is ``components @ (prefix - mean)``. States: ``building`` (keys being
    written), ``active``, ``retired`` (no row keyed by it any more).
    """

    __tablename__ = "search_projections"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    signature: Mapped[str] = mapped_column(String(100))
    kind: Mapped[str] = mapped_column(String(16))
    version: Mapped[int] = mapped_column(Integer)
    prefix_order: Mapped[int] = mapped_column(Integer)
    mean: Mapped[list[float]] = mapped_column(JSON)
    components: Mapped[list[list[float]]] = mapped_column(JSON)
    #: The prefix order each component reads (its weights past it are zero), so that a
    #: query of lower order uses the components it has; ``None``: all ``prefix_order``.
    component_orders: Mapped[list[int] | None] = mapped_column(JSON)
    #: Fit figures: sample and stored rows, captured variance, residual variance per order.
    fit: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: Recall of ``method: approximate`` against the exact answer on a sample of queries.
    recall: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)

    __table_args__ = (
        Index("ix_search_projections_version", "signature", "kind", "version", unique=True),
    )

    @property
    def key_table(self) -> str | None:
        """The ``search_keys`` partition holding this projection's keys in key order, once
        it is ready (``service.domain.search_keys``; PostgreSQL)."""
        name = (self.fit or {}).get("key_table")
        return str(name) if name else None


class Sweep(Base):
    """A grid of jobs over one or two parameters of a base spec."""

    __tablename__ = "sweeps"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    label: Mapped[str] = mapped_column(String(200), default="")
    base: Mapped[dict[str, Any]] = mapped_column(JSON)
    parameters: Mapped[list[dict[str, Any]]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)


class SweepPoint(Base):
    """One grid point of a sweep: its parameter values and the job that solves it."""

    __tablename__ = "sweep_points"

    sweep_id: Mapped[str] = mapped_column(
        ForeignKey("sweeps.id", ondelete="CASCADE"), primary_key=True
    )
    position: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    values: Mapped[dict[str, Any]] = mapped_column(JSON)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), index=True)


class Movement(Base):
    """A measured movement: its samples (SI units) and where they came from."""

    __tablename__ = "movements"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    label: Mapped[str] = mapped_column(String(200), default="")
    subject: Mapped[str] = mapped_column(String(100), default="")
    session: Mapped[str] = mapped_column(String(100), default="")
    trial: Mapped[str] = mapped_column(String(100), default="")
    #: Model type of the joint coordinates or of the inverse kinematics ("" if none).
    model: Mapped[str] = mapped_column(String(40), default="")
    #: "trajectory" (joint samples) or "hand_path" (x-y samples of the hand).
    source: Mapped[str] = mapped_column(String(16))
    #: ``{"t": [...], "values": [[...], ...]}`` or ``{"t": [...] | None, "x": [...], "y": [...]}``.
    samples: Mapped[dict[str, Any]] = mapped_column(JSON, deferred=True, deferred_raiseload=True)
    #: The units the samples were given in (they are stored converted to SI).
    units: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: How the movement was made: the request's options, the file, markers, plane, window.
    details: Mapped[dict[str, Any]] = mapped_column(JSON)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    #: Index of the movement among those ``segment: "auto"`` found in its trial (from 0);
    #: ``None`` for a trial or window stored whole.
    segment: Mapped[int | None] = mapped_column(Integer)
    #: Shared by the movements made from one uploaded file.
    upload_id: Mapped[str | None] = mapped_column(String(36))
    #: ``[{"code", "message", ...}]``: not at rest at an end, several speed peaks, out of
    #: its plane (``service.domain.movements``); fits read them.
    warnings: Mapped[list[dict[str, Any]]] = mapped_column(JSON, default=list, server_default="[]")

    __table_args__ = (
        CheckConstraint("source IN ('trajectory', 'hand_path')", name="ck_movements_source"),
        Index("ix_movements_created", "created_at", "id"),
        Index("ix_movements_upload", "upload_id", "segment"),
    )


class MovementFeature(Base):
    """A coefficient vector of a measured movement (as :class:`Feature` of a result).

    ``signature`` names its space without the order (``order`` holds it); the movement's
    labels and model are kept with the vector so that PostgreSQL filters inside the KNN
    index ``ix_movement_features_knn`` (``knn_key`` of key version 0, by the trigger)."""

    __tablename__ = "movement_features"

    id: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=True)
    movement_id: Mapped[str] = mapped_column(ForeignKey("movements.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(16))
    signature: Mapped[str] = mapped_column(String(100))
    #: The expansion order N of ``vector``.
    order: Mapped[int] = mapped_column("expansion_order", Integer)
    vector: Mapped[list[float]] = mapped_column(JSON)
    #: The projection: values, order rule, noise, residual, frame (``Projection.as_dict``).
    projection: Mapped[dict[str, Any]] = mapped_column(JSON)
    endpoints: Mapped[list[float] | None] = mapped_column(JSON)
    label: Mapped[str] = mapped_column(String(200), default="")
    model: Mapped[str] = mapped_column(String(40), default="")
    subject: Mapped[str] = mapped_column(String(100), default="")
    session: Mapped[str] = mapped_column(String(100), default="")
    trial: Mapped[str] = mapped_column(String(100), default="")
    key_version: Mapped[int] = mapped_column(Integer, default=0, server_default="0")

    __table_args__ = (
        Index("ix_movement_features_signature", "signature", "kind"),
        Index("ix_movement_features_movement", "movement_id"),
    )


class Fit(Base):
    """A fit of a cost mixture to a measured movement (``POST /v1/fits``).

    ``request`` is the validated body; ``state`` queued -> running -> succeeded / failed /
    cancelled; ``phase`` the fit task's step (``start``, ``grid``, ``predict``); ``data``
    what the steps computed so far (the residual fit, the landscape); ``result`` the
    result block of ``GET /v1/fits/{id}``.
    """

    __tablename__ = "fits"

    id: Mapped[str] = mapped_column(String(36), primary_key=True, default=new_id)
    label: Mapped[str] = mapped_column(String(200), default="")
    request: Mapped[dict[str, Any]] = mapped_column(JSON)
    state: Mapped[str] = mapped_column(String(16), default=JobState.queued.value)
    phase: Mapped[str] = mapped_column(String(16), default="start")
    progress: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    data: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    result: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    created_at: Mapped[datetime] = mapped_column(UTCDateTime, default=utcnow)
    finished_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    #: The stored measured movement the fit was made from (``POST /v1/fits`` ``movement_id``).
    movement_id: Mapped[str | None] = mapped_column(String(36))
    #: Held while a worker runs the inline refinement, which beats ``heartbeat_at``.
    claim_token: Mapped[str | None] = mapped_column(String(36))
    worker: Mapped[str | None] = mapped_column(String(200))
    heartbeat_at: Mapped[datetime | None] = mapped_column(UTCDateTime)
    #: Refinement runs whose worker was lost (the reaper fails the fit at ``max_attempts``).
    attempts: Mapped[int] = mapped_column(Integer, default=0, server_default="0")
    #: The task chain that carries the fit on: a task message with another token is dropped.
    task_token: Mapped[str | None] = mapped_column(String(36))
    #: When the latest task message was published; empty while none is (the outbox entry).
    enqueued_at: Mapped[datetime | None] = mapped_column(UTCDateTime)

    __table_args__ = (
        Index("ix_fits_created", "created_at", "id"),
        Index("ix_fits_movement", "movement_id"),
    )


class FitJob(Base):
    """A job a fit created: a grid point (``role`` ``grid``) or the prediction."""

    __tablename__ = "fit_jobs"

    fit_id: Mapped[str] = mapped_column(ForeignKey("fits.id", ondelete="CASCADE"), primary_key=True)
    position: Mapped[int] = mapped_column(Integer, primary_key=True, autoincrement=False)
    role: Mapped[str] = mapped_column(String(16))
    weights: Mapped[list[float]] = mapped_column(JSON)
    job_id: Mapped[str] = mapped_column(ForeignKey("jobs.id"), index=True)


#: Schema objects of migrations 0002 and 0004 that exist on PostgreSQL only (``cube`` columns
#: filled by a trigger and their indexes); the ORM never reads them, so they are not mapped.
POSTGRES_ONLY = {
    ("column", "features", "knn_key"),
    ("column", "features", "endpoints_cube"),
    ("index", "features", "ix_features_knn"),
    ("index", "features", "ix_features_unkeyed"),
    ("column", "movement_features", "knn_key"),
    ("column", "movement_features", "endpoints_cube"),
    ("index", "movement_features", "ix_movement_features_knn"),
}


#: The PostgreSQL-only table of fitted keys (migration 0009) and its partitions
#: (``search_keys_p<projection id>``, created by ``service.domain.search_keys``), read by SQL only.
KEY_TABLES = re.compile(r"^search_keys(_p\d+)?$")


def include_object(
    obj: Any, name: str | None, type_: str, reflected: bool, compare_to: Any
) -> bool:
    """Alembic filter: leave the PostgreSQL-only objects out of model comparisons."""
    table = name if type_ == "table" else getattr(getattr(obj, "table", None), "name", None)
    if reflected and compare_to is None and KEY_TABLES.match(table or ""):
        return False
    return not (reflected and compare_to is None and (type_, table, name) in POSTGRES_ONLY)
