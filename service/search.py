"""Nearest stored movements by d_AB (eqs 22, 73) within one basis signature.

A signature names the space of a vector without its order (``jacobi/m3/n2/v1``: basis, m,
coordinates, layout); a query given with the solver's signature (``jacobi/m3/N10/n2/v1``)
searches the same space. The coefficients are projections on an orthogonal basis (eqs
12-13: ``c_k = 2 int Q phi_k``; eqs 18-19), so the leading ones do not depend on the order
they were computed at, and two vectors of orders N_a and N_b are compared on their common
leading coefficients: ``d_AB`` of eq. 22 over ``k <= min(N_a, N_b)`` of every coordinate
(the first ``2 min(N_a, N_b)`` Fourier coefficients). New results store their joint
features at :data:`~solver.pipeline.FEATURE_ORDER` (20), so a query of any order up to 20
is compared on all its coefficients.

Two execution paths give the same answer on the same data:

- **index** (PostgreSQL): the GiST index ``ix_features_knn (signature, kind, knn_key)`` of
  migration 0002, where ``knn_key`` is a cube of the leading coefficients of each coordinate
  (:func:`key_index`, about 8 components: an R-tree degrades with the dimension, and 22
  dimensions already make it visit most of its pages). Rows stream from a server-side cursor
  in KNN order of the key distance, are ranked by d_AB in numpy, and the stream stops once
  the key distance of the last row exceeds the k-th distance: the key distance is a lower
  bound of d_AB on any common leading coefficients that include the key's (an orthogonal
  projection), so no row left unread can be nearer. Rows with fewer leading coefficients
  than the key have no key and are ranked exactly. The answer is exact, the same as the
  scan's.
- **exact** (SQLite, a query with fewer leading coefficients than the key, or on request):
  every candidate row of the signature is loaded and ranked in numpy. It is the reference
  the indexed search is tested against.

Filters (model, cost type, label, end points within a tolerance) apply in SQL on both paths;
the end-point tolerance is the Chebyshev distance (``<=>`` of cube, ``max |a - b|`` in numpy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from sqlalchemy import (
    ColumnElement,
    Float,
    Select,
    and_,
    bindparam,
    cast,
    func,
    literal_column,
    select,
    text,
)
from sqlalchemy.dialects.postgresql import ARRAY, DOUBLE_PRECISION
from sqlalchemy.orm import Session

from service.features import SignatureError, order_of, parse_signature, per_coordinate
from service.models import Feature, Job, Result

__all__ = [
    "KEY_SIZE",
    "SignatureError",
    "SearchFilters",
    "Query",
    "Hit",
    "Outcome",
    "parse_signature",
    "query_space",
    "key_index",
    "nearest",
    "query_of_job",
    "stored_signatures",
]

#: Components of the KNN key (about; see :func:`key_index`), as in the trigger
#: ``armopt_features_cube`` (migration 0003).
KEY_SIZE = 8
#: Rows per fetch of the KNN stream.
BATCH = 64


@dataclass(frozen=True)
class Query:
    """A query vector in its search space: the signature without order, the order, ``n``."""

    space: str
    basis: str
    n: int
    order: int
    vector: np.ndarray

    @property
    def per(self) -> int:
        """Coefficients per coordinate."""
        return per_coordinate(self.basis, self.order)


def query_space(signature: str, vector: list[float]) -> Query:
    """The :class:`Query` of ``vector`` given with ``signature`` (with or without ``N``);
    raises :class:`SignatureError` when the signature does not parse or the length does
    not fit it."""
    p = parse_signature(signature)
    query = np.asarray(vector, dtype=float)
    order = order_of(signature, query.size)
    return Query(p["space"], p["basis"], p["n"], order, query)


def key_lead(n: int) -> int:
    """Leading coefficients per coordinate in the key: ``ceil(KEY_SIZE / n)``."""
    return math.ceil(KEY_SIZE / n)


def key_index(n: int, per: int) -> list[int]:
    """Positions in a flat vector (``n`` coordinates of ``per`` coefficients) of its KNN
    key: the first :func:`key_lead` coefficients of each coordinate (the lowest orders,
    which carry most of a smooth movement); none when ``per`` is shorter. Mirrors the
    trigger ``armopt_features_cube`` of migration 0003."""
    lead = key_lead(n)
    if per < lead:
        return []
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
    #: Order of the stored vector; the distance is over ``min(order, query order)``.
    order: int = 0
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
    #: The query's search space (signature without order) and order.
    signature: str = ""
    order: int = 0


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


def _base(space: str, kind: str, filters: SearchFilters) -> Select[Any]:
    query = (
        select(
            Feature.id,
            Feature.job_id,
            Feature.result_id,
            Feature.order,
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
        .where(Feature.signature == space, Feature.kind == kind, Result.success.is_(True))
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


def distances(rows: list[Any], query: Query) -> np.ndarray:
    """d_AB (eq. 22) of each row's ``vector`` to the query on their common leading
    coefficients: ``min(per_row, per_query)`` of each of the ``n`` coordinates."""
    d = np.empty(len(rows))
    by_size: dict[int, list[int]] = {}
    for i, row in enumerate(rows):
        by_size.setdefault(len(row.vector), []).append(i)
    q = query.vector.reshape(query.n, query.per)
    for size, members in by_size.items():
        per = size // query.n
        common = min(per, query.per)
        stored = np.asarray([rows[i].vector for i in members], dtype=float)
        stored = stored.reshape(len(members), query.n, per)[:, :, :common]
        d[members] = np.sqrt(np.sum((stored - q[None, :, :common]) ** 2, axis=(1, 2)))
    return d


def _rank(rows: list[Any], query: Query, k: int) -> list[Hit]:
    """The k rows nearest ``query`` by d_AB in numpy, ties by feature id."""
    if not rows:
        return []
    d = distances(rows, query)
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
            order=int(rows[i].order),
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

    ``signature`` may carry the order (the solver's ``jacobi/m3/N10/n2/v1``) or not
    (``jacobi/m3/n2/v1``, the order then follows from the length of ``vector``); stored
    vectors of any order are compared on the leading coefficients they share with it.
    ``method="auto"`` uses the GiST index on PostgreSQL when the query has the key's
    leading coefficients and the exact scan otherwise; ``"index"`` on SQLite or for a
    shorter query falls back to the exact scan with a note.
    """
    query = query_space(signature, vector)
    notes: list[str] = []
    postgres = session.get_bind().dialect.name == "postgresql"
    key = key_index(query.n, query.per)
    use_index = postgres and method != "exact" and bool(key)
    if method == "index" and not postgres:
        notes.append("the cube index exists on PostgreSQL only; exact scan used")
    if postgres and method != "exact" and not key:
        notes.append(
            f"a query of order {query.order} has fewer than the key's {key_lead(query.n)} "
            "leading coefficients per coordinate; exact scan used"
        )
    n_end = None
    if filters.start is not None and filters.end is not None:
        n_end = len(filters.start)
    elif filters.end is not None:
        n_end = query.n if kind == "joint" else 2
    index, values = _endpoint_target(filters, n_end)
    base = _base(query.space, kind, filters)
    if use_index:
        statement = base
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
        unkeyed = list(session.execute(statement.where(text("features.knn_key IS NULL"))).all())
        distance = _cube_distance("features.knn_key", query.vector[key])
        keyed = (
            statement.add_columns(distance.label("key_distance"))
            .where(text("features.knn_key IS NOT NULL"))
            .order_by(distance)
        )
        hits = _pruned(session, keyed, query, k, _rank(unkeyed, query, k))
        return Outcome(hits, "index", None, notes, query.space, query.order)
    rows = list(session.execute(base).all())
    if index:
        rows = [row for row, keep in zip(rows, _endpoint_mask(rows, index, values,
                                                               filters.tolerance)) if keep]
    return Outcome(_rank(rows, query, k), "exact", len(rows), notes, query.space, query.order)


def _cube_distance(column: str, point: np.ndarray) -> ColumnElement[float]:
    """``column <-> cube(point)`` (Euclidean distance of cubes, PostgreSQL)."""
    array = ARRAY(DOUBLE_PRECISION)
    cube = func.cube(cast(bindparam(None, [float(v) for v in point], type_=array), array))
    return literal_column(column).op("<->", return_type=Float)(cube)


def _pruned(session: Session, statement: Select[Any], query: Query, k: int,
            best: list[Any]) -> list[Hit]:
    """The k nearest of ``best`` and of the rows ``statement`` streams in order of their
    ``key_distance``."""
    result = session.execute(statement.execution_options(stream_results=True,
                                                         max_row_buffer=BATCH))
    try:
        for batch in result.partitions(BATCH):
            best = _rank(best + list(batch), query, k)
            if len(best) < k:
                continue
            # unread rows have a key distance >= the last one's, hence d_AB >= it
            if float(batch[-1].key_distance) > best[-1].distance * (1 + 1e-9):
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
