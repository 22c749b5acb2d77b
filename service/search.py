"""Nearest stored movements by d_AB (eqs 22, 73) within one basis signature.

Two execution paths give the same answer on the same data:

- **index** (PostgreSQL): the GiST index ``ix_features_knn (signature, kind, knn_key)`` of
  migration 0002, where ``knn_key`` is a cube of the leading coefficients of each coordinate
  (:func:`key_index`, about 8 components: an R-tree degrades with the dimension, and 22
  dimensions already make it visit most of its pages). Rows stream from a server-side cursor
  in KNN order of the key distance, are ranked by the full d_AB in numpy, and the stream
  stops once the key distance of the last row exceeds the k-th full distance: the key
  distance is a lower bound of d_AB (an orthogonal projection), so no row left unread can
  be nearer. The answer is exact, the same as the scan's.
- **exact** (SQLite, vectors longer than cube's 100 dimensions, or on request): every
  candidate row of the signature is loaded and ranked in numpy. It is the reference the
  indexed search is tested against.

Filters (model, cost type, label, end points within a tolerance) apply in SQL on both paths;
the end-point tolerance is the Chebyshev distance (``<=>`` of cube, ``max |a - b|`` in numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from sqlalchemy import Select, and_, bindparam, select, text
from sqlalchemy.orm import Session

from service.models import Feature, Job, Result

__all__ = [
    "CUBE_MAX_DIM",
    "SearchFilters",
    "Hit",
    "Outcome",
    "parse_signature",
    "signature_size",
    "nearest",
    "query_of_job",
]

#: Largest dimension the ``cube`` extension accepts.
CUBE_MAX_DIM = 100
#: Components of the KNN key (about; see :func:`key_index`), as in migration 0002's trigger.
KEY_SIZE = 8
#: Rows per fetch of the KNN stream.
BATCH = 64


class SignatureError(ValueError):
    """A signature that does not parse, or a vector of the wrong length for it."""


def parse_signature(sig: str) -> dict[str, Any]:
    """``"jacobi/m3/N10/n2/v1"`` -> ``{"basis": "jacobi", "m": 3, "order": 10, "n": 2, "v": 1}``.

    A hand path in the chord frame ends in ``/chord`` (``"frame": "chord"``)."""
    frame = "chord" if sig.endswith("/chord") else None
    try:
        basis, m, order, n, version = sig.removesuffix("/chord").split("/")
        if basis not in ("jacobi", "fourier") or not (
            m[0] == "m" and order[0] == "N" and n[0] == "n" and version[0] == "v"
        ):
            raise ValueError
        return {
            "basis": basis,
            "m": int(m[1:]),
            "order": int(order[1:]),
            "n": int(n[1:]),
            "v": int(version[1:]),
            **({"frame": frame} if frame else {}),
        }
    except (ValueError, IndexError):
        raise SignatureError(
            f"signature {sig!r} is not of the form basis/m<m>/N<order>/n<coordinates>/v<layout>"
            ', e.g. "jacobi/m3/N10/n2/v1"'
        ) from None


def signature_size(sig: str) -> int:
    """Length of a flat vector of signature ``sig``: ``n (N + 1)`` (Jacobi) or ``2 n N``."""
    p = parse_signature(sig)
    per = p["order"] + 1 if p["basis"] == "jacobi" else 2 * p["order"]
    return p["n"] * per


def key_index(signature: str, size: int) -> list[int]:
    """Positions in a flat vector of its KNN key: the first ``ceil(KEY_SIZE / n)``
    coefficients of each of the n coordinates (the lowest orders, which carry most of a
    smooth movement). Mirrors the trigger ``armopt_features_cube`` of migration 0002."""
    try:
        n = parse_signature(signature)["n"]
    except SignatureError:
        n = 0
    if n < 1 or size % n:
        n = 1
    per = size // n
    lead = min(per, math.ceil(KEY_SIZE / n))
    return [i * per + j for i in range(n) for j in range(lead)]


@dataclass(frozen=True)
class SearchFilters:
    """Optional restrictions of a search; ``None`` means any."""

    model: str | None = None
    cost: str | None = None
    label: str | None = None
    #: Start positions (q(0), or the hand's start x-y) the stored movement must match.
    start: list[float] | None = None
    #: End positions the stored movement must match.
    end: list[float] | None = None
    #: Largest allowed ``|stored - given|`` of each start/end value.
    tolerance: float = 1e-6
    #: A result to leave out (the query's own).
    exclude_result: str | None = None


@dataclass(frozen=True)
class Hit:
    """One stored movement near the query."""

    feature_id: int
    job_id: str
    result_id: str
    label: str
    model: str
    cost_type: str
    cost: float | None
    emax: float | None
    distance: float
    endpoints: list[float] | None
    vector: list[float] | None = field(default=None, repr=False)

    @property
    def id(self) -> int:
        """The feature id, so that hits rank alongside database rows (:func:`_rank`)."""
        return self.feature_id


@dataclass
class Outcome:
    """The answer of :func:`nearest`."""

    hits: list[Hit]
    method: Literal["index", "exact"]
    candidates: int | None
    notes: list[str] = field(default_factory=list)


def _endpoint_target(filters: SearchFilters, n_end: int | None) -> tuple[list[int], list[float]]:
    """0-based positions in ``endpoints`` and the values they must match."""
    index: list[int] = []
    values: list[float] = []
    half = n_end
    if filters.start is not None:
        index += list(range(len(filters.start)))
        values += list(filters.start)
    if filters.end is not None:
        if half is None:
            half = len(filters.end)
        index += [half + i for i in range(len(filters.end))]
        values += list(filters.end)
    return index, values


def _base(signature: str, kind: str, filters: SearchFilters) -> Select[Any]:
    query = (
        select(
            Feature.id,
            Feature.job_id,
            Feature.result_id,
            Feature.vector,
            Feature.endpoints,
            Job.label,
            Job.model,
            Job.cost.label("cost_type"),
            Result.cost,
            Result.emax,
        )
        .join(Job, Job.id == Feature.job_id)
        .join(Result, Result.id == Feature.result_id)
        .where(Feature.signature == signature, Feature.kind == kind, Result.success.is_(True))
    )
    for column, value in ((Job.model, filters.model), (Job.cost, filters.cost),
                          (Job.label, filters.label)):
        if value is not None:
            query = query.where(column == value)
    if filters.exclude_result is not None:
        query = query.where(Feature.result_id != filters.exclude_result)
    return query


def _endpoint_mask(rows: list[Any], index: list[int], values: list[float], tol: float) -> np.ndarray:
    keep = np.zeros(len(rows), dtype=bool)
    target = np.asarray(values)
    for i, row in enumerate(rows):
        ends = row.endpoints
        if ends is None or len(ends) <= max(index):
            continue
        keep[i] = np.max(np.abs(np.asarray(ends, dtype=float)[index] - target)) <= tol
    return keep


def _rank(rows: list[Any], query: np.ndarray, k: int) -> list[Hit]:
    """The k rows nearest ``query`` by d_AB in numpy, ties by feature id."""
    if not rows:
        return []
    vectors = np.asarray([row.vector for row in rows], dtype=float)
    d = np.sqrt(np.sum((vectors - query[None, :]) ** 2, axis=1))
    ids = np.asarray([row.id for row in rows])
    order = np.lexsort((ids, d))[:k]
    return [
        Hit(
            feature_id=int(rows[i].id),
            job_id=rows[i].job_id,
            result_id=rows[i].result_id,
            label=rows[i].label,
            model=rows[i].model,
            cost_type=rows[i].cost_type,
            cost=rows[i].cost,
            emax=rows[i].emax,
            distance=float(d[i]),
            endpoints=rows[i].endpoints,
            vector=rows[i].vector,
        )
        for i in order
    ]


def nearest(
    session: Session,
    signature: str,
    kind: str,
    vector: list[float],
    k: int,
    filters: SearchFilters = SearchFilters(),
    method: Literal["auto", "index", "exact"] = "auto",
) -> Outcome:
    """The ``k`` stored movements of ``signature``/``kind`` nearest ``vector`` by d_AB.

    ``method="auto"`` uses the GiST index on PostgreSQL when the vector has at most
    :data:`CUBE_MAX_DIM` components and the exact scan otherwise; ``"index"`` on SQLite or
    for a longer vector falls back to the exact scan with a note.
    """
    query = np.asarray(vector, dtype=float)
    expected = signature_size(signature)
    if query.size != expected:
        raise SignatureError(
            f"a vector of signature {signature} has {expected} components, got {query.size}"
        )
    notes: list[str] = []
    postgres = session.get_bind().dialect.name == "postgresql"
    use_index = postgres and method != "exact" and query.size <= CUBE_MAX_DIM
    if method == "index" and not postgres:
        notes.append("the cube index exists on PostgreSQL only; exact scan used")
    if postgres and method != "exact" and query.size > CUBE_MAX_DIM:
        notes.append(
            f"vectors of {query.size} components exceed cube's {CUBE_MAX_DIM} dimensions; "
            "exact scan used"
        )
    n_end = None
    if filters.start is not None and filters.end is not None:
        n_end = len(filters.start)
    elif filters.end is not None:
        n_end = parse_signature(signature)["n"] if kind == "joint" else 2
    index, values = _endpoint_target(filters, n_end)
    base = _base(signature, kind, filters)
    if use_index:
        statement = base.where(text("features.knn_key IS NOT NULL"))
        if index:
            statement = statement.where(
                text(
                    "CASE WHEN cube_dim(features.endpoints_cube) >= :ep_dim THEN "
                    "cube_subset(features.endpoints_cube, CAST(:ep_index AS int[])) "
                    "<=> cube(CAST(:ep_values AS float8[])) <= :ep_tol ELSE false END"
                ).bindparams(
                    bindparam("ep_dim", max(index) + 1),
                    bindparam("ep_index", [i + 1 for i in index]),
                    bindparam("ep_values", [float(v) for v in values]),
                    bindparam("ep_tol", float(filters.tolerance)),
                )
            )
        key = key_index(signature, query.size)
        statement = statement.order_by(
            text("features.knn_key <-> cube(CAST(:q AS float8[]))").bindparams(
                bindparam("q", [float(v) for v in query[key]])
            )
        )
        return Outcome(_pruned(session, statement, query, key, k), "index", None, notes)
    rows = list(session.execute(base).all())
    if index:
        rows = [row for row, keep in zip(rows, _endpoint_mask(rows, index, values,
                                                               filters.tolerance)) if keep]
    return Outcome(_rank(rows, query, k), "exact", len(rows), notes)


def _pruned(session: Session, statement: Select[Any], query: np.ndarray, key: list[int],
            k: int) -> list[Hit]:
    """The k nearest of the rows ``statement`` streams in order of the key distance."""
    result = session.execute(statement.execution_options(stream_results=True,
                                                         max_row_buffer=BATCH))
    best: list[Any] = []
    try:
        for batch in result.partitions(BATCH):
            best = _rank(best + list(batch), query, k)
            if len(best) < k:
                continue
            last = np.asarray(batch[-1].vector, dtype=float)[key]
            bound = float(np.sqrt(np.sum((last - query[key]) ** 2)))
            # unread rows have a key distance >= bound, hence d_AB >= bound
            if bound > best[-1].distance * (1 + 1e-9):
                break
    finally:
        result.close()
    return _rank(best, query, k)


def query_of_job(session: Session, job_id: str, kind: str) -> tuple[Job | None, Feature | None]:
    """The job and its stored feature of ``kind`` (via its result, which may be shared)."""
    job = session.get(Job, job_id)
    if job is None or job.result_id is None:
        return job, None
    feature = session.scalars(
        select(Feature)
        .where(and_(Feature.result_id == job.result_id, Feature.kind == kind))
        .order_by(Feature.id)
        .limit(1)
    ).first()
    return job, feature


def stored_signatures(session: Session, kind: str, basis: str | None = None) -> dict[str, int]:
    """Signatures of stored features of ``kind`` with their counts (for "no match" hints)."""
    from sqlalchemy import func

    query = (
        select(Feature.signature, func.count())
        .where(Feature.kind == kind)
        .group_by(Feature.signature)
        .order_by(func.count().desc())
    )
    out = {sig: int(count) for sig, count in session.execute(query).all()}
    if basis is not None:
        out = {sig: c for sig, c in out.items() if sig.startswith(basis + "/")}
    return out
