"""Nearest stored movements by d_AB (eqs 22, 73) within one basis signature.

A signature names the space of a vector without its order (``jacobi/m3/n2/v1``: basis, m,
coordinates, layout); a query given with the solver's signature (``jacobi/m3/N10/n2/v1``)
searches the same space. The coefficients are projections on an orthogonal basis (eqs
12-13: ``c_k = 2 int Q phi_k``; eqs 18-19), so the leading ones do not depend on the order
they were computed at, and two vectors of orders N_a and N_b are compared on their common
leading coefficients: ``d_AB`` of eq. 22 over ``k <= min(N_a, N_b)`` of every coordinate
(the first ``2 min(N_a, N_b)`` Fourier coefficients). New results store their joint and
hand-path features at :data:`~solver.pipeline.FEATURE_ORDER` (20), so a query of any order
up to 20 is compared on all its coefficients.

Two stores are searched alike (:class:`Store`): computed movements (``features``, rows of
results) and measured ones (``movement_features``, ``POST /v1/movements``), each with its
filters inside its GiST index.

Three execution paths:

- **index** (PostgreSQL, exact): the GiST index ``ix_features_knn (signature, kind,
  key_version, knn_key, label, model, cost_type, endpoints_cube)`` (migration 0004; for
  measured movements ``ix_movement_features_knn``, migration 0008, with subject, session
  and trial). The ``knn_key`` of a row is an orthonormal projection of its coefficients of
  at most :data:`KEY_SIZE` components: the leading coefficients of each coordinate (key
  version 0), or the leading principal components of the signature's stored vectors (a
  fitted :class:`~service.core.tables.SearchProjection`, version >= 1,
  ``service.domain.search_keys``).
  Each component reads the coefficients up to some order (:attr:`KeySpace.needs`); a
  query of lower order than some components is matched on the components it has: its key
  is a box, unbounded along the others, and the cube distance ``<->`` from a row's key to
  it is the distance on those components alone. For each key version in use the rows are
  read in KNN order of the key distance, filtered inside the index (labels, model, cost
  type, end-point box), in rounds of one statement (``max(2 k, 16)`` rows per version,
  then 4x more), ranked by d_AB in numpy, and a version's stream stops once the key
  distance of its last row exceeds the k-th distance found so far. A key distance is a
  lower bound of d_AB on any common leading coefficients that include the ones its
  components read (an orthogonal projection: ``|P (a - b)| <= |a - b|``), so no row left
  unread can be nearer: the answer is the exact scan's. Rows without a key (fewer leading
  coefficients than it) are ranked exactly.
- **exact** (SQLite, a query without a coefficient any key component reads, or on
  request): every candidate row of the signature is loaded and ranked in numpy. It is the
  reference the indexed search is tested against.
- **approximate** (PostgreSQL, on request): the first :data:`APPROX_ROWS` rows of each
  key's KNN stream, ranked by d_AB, without the stopping bound; the recall against the
  exact answer measured on a sample of stored queries when the key was fitted is reported.

Filters are the same on all paths: equality on the store's label columns (computed:
model, cost type, label; measured: model, label, subject, session, trial), and each given
start/end value ``v`` with ``v - tol <= stored <= v + tol`` (``<@`` of a cube box in SQL,
the same comparisons in numpy). Computed movements are those of user jobs unless the
filters ``include`` the jobs of fits or sweeps (``purpose``, migration 0011): a condition
of the statement, checked on the rows the KNN streams read (the ``eligible`` flag of a key
partition's rows), so the answer stays exact.
"""

from __future__ import annotations

import math
import typing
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
    false,
    func,
    literal,
    literal_column,
    null,
    select,
    text,
    true,
    union_all,
)
from sqlalchemy import column as sql_column
from sqlalchemy import table as sql_table
from sqlalchemy.dialects.postgresql import ARRAY, DOUBLE_PRECISION
from sqlalchemy.orm import Session

from service.core.tables import Feature, Job, MovementFeature, Result, SearchProjection
from service.domain.features import SignatureError, order_of, parse_signature, per_coordinate

__all__ = [
    "KEY_SIZE",
    "APPROX_ROWS",
    "SignatureError",
    "SearchFilters",
    "PURPOSES",
    "Store",
    "COMPUTED",
    "MEASURED",
    "STORES",
    "Query",
    "KeySpace",
    "Hit",
    "Outcome",
    "parse_signature",
    "query_space",
    "key_lead",
    "key_spaces",
    "distances",
    "nearest",
    "query_of_job",
    "stored_signatures",
]

#: Components of the KNN key, as in the trigger ``armopt_features_cube`` (migration 0003).
KEY_SIZE = 8
#: Least rows of each KNN stream read in the first round (2 k if more; then 4x more per
#: round): with a filter the index must find that many matching rows. An unfiltered query
#: on a fitted key reads at least the rows its stream needed on the fit's sample queries
#: (:attr:`KeySpace.first_rows`).
FIRST_ROWS = 16
#: Rows of each key's KNN stream that ``method: approximate`` ranks.
APPROX_ROWS = 128
Method = Literal["auto", "index", "exact", "approximate"]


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


@dataclass(frozen=True)
class KeySpace:
    """One key version: 0 (leading coefficients) or a fitted projection of the leading
    ``per`` coefficients of each coordinate, ``components @ (prefix - mean)``."""

    version: int
    n: int
    #: Coefficients per coordinate the key reads.
    per: int
    #: Coefficients per coordinate each component reads (its weights past them are zero).
    needs: np.ndarray
    mean: np.ndarray | None = None
    components: np.ndarray | None = None
    recall: dict[str, Any] | None = None
    active: bool = True
    #: The :class:`~service.core.tables.SearchProjection` (fitted keys only).
    projection_id: int | None = None
    #: Whether the projection's keys are in its ``search_keys`` partition, filled in key
    #: order (``service.domain.search_keys.build_key_table``): its stream reads them there.
    key_table: bool = False

    @classmethod
    def leading(cls, n: int) -> KeySpace:
        lead = key_lead(n)
        return cls(0, n, lead, np.tile(np.arange(1, lead + 1), n))

    @classmethod
    def of(cls, projection: SearchProjection, basis: str, n: int) -> KeySpace:
        per = per_coordinate(basis, projection.prefix_order)
        components = np.asarray(projection.components, dtype=float)
        orders = projection.component_orders or [projection.prefix_order] * len(components)
        return cls(
            projection.version,
            n,
            per,
            np.asarray([per_coordinate(basis, o) for o in orders]),
            np.asarray(projection.mean, dtype=float),
            components,
            projection.recall,
            projection.state == "active",
            projection.id,
            projection.key_table is not None,
        )

    def first_rows(self, k: int) -> int:
        """Rows of this key's stream an unfiltered k-nearest query reads in its first round:
        the 95th percentile of the rows the stream needed (key distance within the k-th
        d_AB, plus one) on the stored queries of the fit's recall sample, scaled to ``k``;
        0 when not measured."""
        if not self.recall or "rows_needed_p95" not in self.recall:
            return 0
        return int(math.ceil(self.recall["rows_needed_p95"] * k / self.recall["k"]))

    def keys(self, vectors: np.ndarray) -> np.ndarray:
        """Keys of flat vectors of one length, shape (rows, size) -> (rows, components);
        the vectors must have at least :attr:`per` coefficients per coordinate."""
        rows = vectors.shape[0]
        per_x = vectors.shape[1] // self.n
        prefix = vectors.reshape(rows, self.n, per_x)[:, :, : self.per].reshape(rows, -1)
        if self.components is None:
            return prefix
        assert self.mean is not None
        return typing.cast("np.ndarray", (prefix - self.mean) @ self.components.T)

    def key(self, query: Query) -> np.ndarray | None:
        """The query's key: NaN for the components that read coefficients the query does
        not have; ``None`` when it has none of them."""
        usable = self.needs <= query.per
        if not usable.any():
            return None
        if query.per >= self.per:
            return typing.cast("np.ndarray", self.keys(query.vector[None, :])[0])
        q = query.vector.reshape(self.n, query.per)
        if self.components is None:
            prefix = np.full((self.n, self.per), np.nan)
            prefix[:, : query.per] = q
            return prefix.ravel()
        assert self.mean is not None
        prefix = self.mean.reshape(self.n, self.per).copy()  # no weight past a component's
        prefix[:, : query.per] = q
        key = self.components @ (prefix.ravel() - self.mean)
        return np.where(usable, key, np.nan)


def key_spaces(
    session: Session, space: str, kind: str, store: Store | None = None
) -> list[KeySpace]:
    """The key versions rows of ``space``/``kind`` may carry: 0, then (computed movements)
    the fitted projections being built or active (``service.domain.search_keys``)."""
    p = parse_signature(space)
    if store is not None and store.target == "measured":
        return [KeySpace.leading(p["n"])]
    projections = session.scalars(
        select(SearchProjection)
        .where(
            SearchProjection.signature == space,
            SearchProjection.kind == kind,
            SearchProjection.state.in_(("building", "active")),
        )
        .order_by(SearchProjection.version)
    ).all()
    return [KeySpace.leading(p["n"])] + [KeySpace.of(x, p["basis"], p["n"]) for x in projections]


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
    #: Measured movements only: their labels, and a movement to leave out.
    subject: str | None = None
    session: str | None = None
    trial: str | None = None
    exclude_movement: str | None = None
    #: Computed movements only: the purposes searched besides ``user`` (``fit``, ``sweep``:
    #: the jobs fits and sweeps made, left out by default).
    include: tuple[str, ...] = ()


#: Purposes of computed movements (:attr:`service.core.tables.Job.purpose`) besides ``user``.
PURPOSES = ("fit", "sweep")


@dataclass(frozen=True)
class Store:
    """A table of searchable vectors, its columns and the filters that apply to it."""

    target: Literal["computed", "measured"]
    table: Any
    columns: tuple[Any, ...]
    #: :class:`SearchFilters` field -> column compared for equality.
    filters: tuple[tuple[str, Any], ...]
    #: :class:`SearchFilters` field of the row to leave out, and its column.
    exclude: tuple[str, Any]
    #: The column of the rows' purpose (computed movements), or None.
    purpose: Any = None

    @property
    def name(self) -> str:
        return str(self.table.__tablename__)

    def column(self, name: str) -> Any:
        """A PostgreSQL-only column (``knn_key``, ``endpoints_cube``) of the table."""
        return literal_column(f"{self.name}.{name}")


@dataclass(frozen=True)
class Hit:
    """One stored movement near the query."""

    feature_id: int
    job_id: str | None
    result_id: str | None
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
    target: Literal["computed", "measured"] = "computed"
    movement_id: str | None = None
    subject: str | None = None
    session: str | None = None
    trial: str | None = None


@dataclass
class Outcome:
    """The answer of :func:`nearest`."""

    hits: list[Hit]
    method: Literal["index", "exact", "approximate"]
    candidates: int | None
    notes: list[str] = field(default_factory=list)
    #: The query's search space (signature without order) and order.
    signature: str = ""
    order: int = 0
    #: Rows read from the database (all paths).
    rows_read: int = 0
    #: ``method: approximate``: the recall measured when its key was fitted, if any.
    recall: dict[str, Any] | None = None
    #: ``method: index``: the rows of the longest key stream whose key distance is within
    #: the k-th d_AB, plus one: the least first round that would have sufficed.
    rows_needed: int | None = None


@dataclass(frozen=True)
class _Box:
    """End-point filter: ``lower <= endpoints <= upper`` on ``size`` stored values."""

    size: int
    lower: list[float]
    upper: list[float]


def _box(filters: SearchFilters, kind: str, n: int) -> _Box | None:
    """The end-point box of the filters: stored endpoints have ``2 n`` (joint) or 4 (hand
    path) values, start then end; unconstrained values are within +-inf."""
    if filters.start is None and filters.end is None:
        return None
    size = 2 * n if kind == "joint" else 4
    half = size // 2
    if filters.start is not None and filters.end is not None:
        half = len(filters.start)
    lower, upper = [-math.inf] * size, [math.inf] * size
    given = [(i, v) for i, v in enumerate(filters.start or [])]
    given += [(half + i, v) for i, v in enumerate(filters.end or [])]
    if any(i >= size for i, _ in given):
        return _Box(size, [], [])  # more values than stored: nothing matches
    tol = float(filters.tolerance)
    for i, v in given:
        lower[i], upper[i] = float(v) - tol, float(v) + tol
    return _Box(size, lower, upper)


def _in_box(ends: list[float] | None, box: _Box) -> bool:
    if ends is None or len(ends) != box.size or not box.lower:
        return False
    e = np.asarray(ends, dtype=float)
    return bool(np.all(e >= np.asarray(box.lower)) and np.all(e <= np.asarray(box.upper)))


COMPUTED = Store(
    "computed",
    Feature,
    (
        Feature.id,
        Feature.job_id,
        Feature.result_id,
        Feature.order.label("order"),
        Feature.vector,
        Feature.endpoints,
        Feature.label,
        Feature.model,
        Feature.cost_type,
    ),
    (("model", Feature.model), ("cost", Feature.cost_type), ("label", Feature.label)),
    ("exclude_result", Feature.result_id),
    Feature.purpose,
)
MEASURED = Store(
    "measured",
    MovementFeature,
    (
        MovementFeature.id,
        MovementFeature.movement_id,
        MovementFeature.order.label("order"),
        MovementFeature.vector,
        MovementFeature.endpoints,
        MovementFeature.label,
        MovementFeature.model,
        MovementFeature.subject,
        MovementFeature.session,
        MovementFeature.trial,
    ),
    (
        ("model", MovementFeature.model),
        ("label", MovementFeature.label),
        ("subject", MovementFeature.subject),
        ("session", MovementFeature.session),
        ("trial", MovementFeature.trial),
    ),
    ("exclude_movement", MovementFeature.movement_id),
)
STORES = {"computed": COMPUTED, "measured": MEASURED}


def _base(store: Store, space: str, kind: str, filters: SearchFilters) -> Select[Any]:
    table = store.table
    query: Select[Any] = select(*store.columns).where(table.signature == space, table.kind == kind)
    for name, column in store.filters:
        value = getattr(filters, name)
        if value is not None:
            query = query.where(column == value)
    name, column = store.exclude
    if getattr(filters, name) is not None:
        query = query.where(column != getattr(filters, name))
    if store.purpose is not None and set(filters.include) != set(PURPOSES):
        query = query.where(store.purpose.in_(("user", *filters.include)))
    return query


def _floats(values: list[float] | np.ndarray) -> ColumnElement[Any]:
    array = ARRAY(DOUBLE_PRECISION)
    out: ColumnElement[Any] = cast(bindparam(None, [float(v) for v in values], type_=array), array)
    return out


def _cube(key: np.ndarray) -> ColumnElement[Any]:
    """The cube of a query key: a point, or where components are NaN (the query lacks
    their coefficients) a box unbounded along them, so that ``<->`` ignores them."""
    missing = np.isnan(key)
    if not missing.any():
        return func.cube(_floats(key))
    return func.cube(
        _floats(np.where(missing, -np.inf, key)), _floats(np.where(missing, np.inf, key))
    )


def _in_box_sql(cube: ColumnElement[Any], box: _Box) -> list[ColumnElement[Any]]:
    """The end-point filter on a cube column: ``cube <@ box`` (inside a GiST index)."""
    if not box.lower:
        return [false()]
    contained = cube.op("<@", is_comparison=True)(func.cube(_floats(box.lower), _floats(box.upper)))
    return [contained, func.cube_dim(cube) == box.size]


def _with_box(store: Store, statement: Select[Any], box: _Box | None) -> Select[Any]:
    """The end-point filter of a store's rows in SQL."""
    if box is None:
        return statement
    return statement.where(*_in_box_sql(store.column("endpoints_cube"), box))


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


def _hit(row: Any, distance: float, target: str) -> Hit:
    get = row._mapping.get
    return Hit(
        feature_id=int(row.id),
        job_id=get("job_id"),
        result_id=get("result_id"),
        label=row.label,
        model=row.model,
        cost_type=get("cost_type") or "",
        cost=get("cost"),
        emax=get("emax"),
        distance=distance,
        endpoints=row.endpoints,
        order=int(row.order),
        vector=row.vector,
        target=target,  # type: ignore[arg-type]
        movement_id=get("movement_id"),
        subject=get("subject"),
        session=get("session"),
        trial=get("trial"),
    )


def nearest(
    session: Session,
    signature: str,
    kind: str,
    vector: list[float],
    k: int,
    filters: SearchFilters = SearchFilters(),
    method: Method = "auto",
    target: Literal["computed", "measured"] = "computed",
) -> Outcome:
    """The ``k`` stored movements of ``signature``/``kind`` nearest ``vector`` by d_AB.

    ``signature`` may carry the order (the solver's ``jacobi/m3/N10/n2/v1``) or not
    (``jacobi/m3/n2/v1``, the order then follows from the length of ``vector``); stored
    vectors of any order are compared on the leading coefficients they share with it.
    ``target`` is the store: computed movements (results) or measured ones.
    ``method="auto"`` and ``"index"`` use the GiST index on PostgreSQL when the query has
    coefficients of each key in use, and the exact scan otherwise (with a note);
    ``"approximate"`` reads a fixed number of rows per key (PostgreSQL; exact elsewhere).
    """
    store = STORES[target]
    query = query_space(signature, vector)
    notes: list[str] = []
    postgres = session.get_bind().dialect.name == "postgresql"
    box = _box(filters, kind, query.n)
    base = _base(store, query.space, kind, filters)
    if method in ("index", "approximate") and not postgres:
        notes.append("the cube index exists on PostgreSQL only; exact scan used")
    if postgres and method != "exact":
        spaces = key_spaces(session, query.space, kind, store)
        short = [s for s in spaces if s.key(query) is None]
        if not short:
            return _indexed(
                session,
                store,
                _with_box(store, base, box),
                query,
                k,
                spaces,
                "approximate" if method == "approximate" else "index",
                notes,
                _Pruning(filters, box),
            )
        notes.append(
            f"a query of order {query.order} has none of the coefficients that key version "
            f"{short[0].version} reads; exact scan used"
        )
    rows = list(session.execute(base).all())
    read = len(rows)
    if box is not None:
        rows = [row for row in rows if _in_box(row.endpoints, box)]
    best = _Nearest(query, k)
    best.add(rows)
    hits = best.hits(session, store)
    return Outcome(hits, "exact", len(rows), notes, query.space, query.order, read)


def _indexed(
    session: Session,
    store: Store,
    statement: Select[Any],
    query: Query,
    k: int,
    spaces: list[KeySpace],
    method: Literal["index", "approximate"],
    notes: list[str],
    pruning: _Pruning,
) -> Outcome:
    """The k nearest by the KNN streams of every key version, read in rounds of one
    statement each (a ``UNION ALL`` of one ``ORDER BY key distance LIMIT`` part per stream
    still open, and in the first round the rows without a key). A round reads each row's
    id, vector and key distance only; the k nearest are then read whole, with their
    result's cost and E_max, by one more statement. The first round reads
    ``max(2 k, FIRST_ROWS)`` rows of each stream, or for an unfiltered query the rows its
    key needed on the fit's sample (:meth:`KeySpace.first_rows`) if more.

    A key version whose keys are in a ``search_keys`` partition (:attr:`KeySpace.key_table`)
    is streamed from there, filtered by its copies of the label columns and end points; a
    row read there is ranked only if its feature still has that key version and passes
    every filter (``eligible``): a row re-keyed since, or whose vector changed (the trigger
    gives it version 0), is in another stream, so each row is ranked from one stream."""
    table = store.table
    knn_key = store.column("knn_key")
    stream = statement.with_only_columns(table.id, table.vector)
    least = max(2 * k, FIRST_ROWS)
    window = {
        i: (
            0,
            APPROX_ROWS
            if method == "approximate"
            else max(least, 0 if pruning.filtered(store) else s.first_rows(k)),
        )
        for i, s in enumerate(spaces)
    }

    def part(i: int, offset: int, limit: int) -> Select[Any]:
        space = spaces[i]
        point = space.key(query)
        assert point is not None
        if space.key_table:
            return _key_table_part(statement, store, space, point, pruning, offset, limit, i)
        distance = knn_key.op("<->", return_type=Float)(_cube(point))
        return (
            stream.add_columns(
                literal(i).label("part"), distance.label("key_distance"), true().label("eligible")
            )
            .where(table.key_version == space.version, knn_key.is_not(None))
            .order_by(distance)
            .offset(offset)
            .limit(limit)
        )

    best = _Nearest(query, k)
    key_distances: dict[int, list[float]] = {i: [] for i in window}
    read, first = 0, True
    # The planner underestimates how many rows pass a label and end-point filter (a cube
    # <@ has a fixed selectivity of 0.1 %) and would then sort the matching rows of a whole
    # partition instead of reading the few nearest in KNN order: for the rounds, no sort.
    session.execute(text("SET LOCAL enable_sort = off"))
    session.execute(text("SET LOCAL enable_bitmapscan = off"))
    while window:
        parts = [part(i, offset, limit) for i, (offset, limit) in window.items()]
        if first:
            parts.append(
                stream.add_columns(
                    literal(-1).label("part"),
                    null().cast(Float).label("key_distance"),
                    true().label("eligible"),
                ).where(knn_key.is_(None))
            )
        rows = list(session.execute(union_all(*parts)).all())
        read += len(rows)
        best.add([row for row in rows if row.eligible])
        first = False
        if method == "approximate":
            break
        for i, (offset, limit) in list(window.items()):
            got = [row.key_distance for row in rows if row.part == i]
            key_distances[i] += got
            # unread rows of stream i have a key distance >= the largest read, hence d_AB >= it
            if len(got) < limit or (best.full and max(got) > best.radius * (1 + 1e-9)):
                del window[i]
            else:
                window[i] = (offset + limit, 4 * limit)
    recall = None
    if method == "approximate":
        keyed = [s for s in spaces if s.active]
        recall = keyed[-1].recall
        notes.append(
            f"approximate: the first {APPROX_ROWS} rows of each key's KNN stream, ranked by "
            "d_AB; not guaranteed exact"
            + (
                f" (recall@{recall['k']} {recall['recall']:.3f} on {recall['queries']} stored "
                f"queries, key version {keyed[-1].version})"
                if recall
                else ""
            )
        )
    session.execute(text("RESET enable_sort"))
    session.execute(text("RESET enable_bitmapscan"))
    needed = None
    if method == "index" and best.full:
        bound = best.radius * (1 + 1e-9)
        needed = max(sum(d <= bound for d in got) + 1 for got in key_distances.values())
    hits = best.hits(session, store)
    return Outcome(hits, method, None, notes, query.space, query.order, read, recall, needed)


#: The partitioned table of fitted keys in key order (migration 0009; PostgreSQL).
SEARCH_KEYS = sql_table(
    "search_keys",
    *map(
        sql_column,
        (
            "projection_id",
            "feature_id",
            "knn_key",
            "label",
            "model",
            "cost_type",
            "endpoints_cube",
        ),
    ),
)


@dataclass(frozen=True)
class _Pruning:
    """The filters of a query, for the KNN scans that check them inside an index."""

    filters: SearchFilters
    box: _Box | None

    def filtered(self, store: Store) -> bool:
        """Whether any filter of the store's label columns or end points is set."""
        return self.box is not None or any(getattr(self.filters, f) for f, _ in store.filters)

    def conditions(self, store: Store) -> list[ColumnElement[Any]]:
        """The filters on :data:`SEARCH_KEYS`' copies of the label columns and end points."""
        out: list[ColumnElement[Any]] = [
            SEARCH_KEYS.c[column.key] == getattr(self.filters, name)
            for name, column in store.filters
            if getattr(self.filters, name) is not None
        ]
        if self.box is not None:
            out += _in_box_sql(SEARCH_KEYS.c.endpoints_cube, self.box)
        return out


def _key_table_part(
    statement: Select[Any],
    store: Store,
    space: KeySpace,
    point: np.ndarray,
    pruning: _Pruning,
    offset: int,
    limit: int,
    part: int,
) -> Select[Any]:
    """One round of the stream of a key version from its ``search_keys`` partition: the
    KNN scan in a subquery (so that its LIMIT applies to the index scan), joined to the
    features for the vectors and the ``eligible`` flag (the statement's own conditions and
    the key version)."""
    keys = SEARCH_KEYS
    distance = keys.c.knn_key.op("<->", return_type=Float)(_cube(point))
    nearest_keys = (
        select(keys.c.feature_id, distance.label("key_distance"))
        .where(keys.c.projection_id == space.projection_id, *pruning.conditions(store))
        .order_by(distance)
        .offset(offset)
        .limit(limit)
        .subquery()
    )
    table = store.table
    eligible = table.key_version == space.version
    if statement.whereclause is not None:
        eligible = and_(statement.whereclause, eligible)
    return select(
        table.id,
        table.vector,
        literal(part).label("part"),
        nearest_keys.c.key_distance,
        eligible.label("eligible"),
    ).join_from(nearest_keys, table, table.id == nearest_keys.c.feature_id)


class _Nearest:
    """The k rows nearest a query among those read so far: their ids and d_AB, ties by id."""

    def __init__(self, query: Query, k: int) -> None:
        self.query, self.k = query, k
        self.ids = np.empty(0, dtype=np.int64)
        self.distances = np.empty(0)

    def add(self, rows: list[Any]) -> None:
        """Rank ``rows`` (with ``id`` and ``vector``) in with the nearest so far."""
        if not rows:
            return
        ids = np.concatenate([self.ids, [row.id for row in rows]])
        d = np.concatenate([self.distances, distances(rows, self.query)])
        order = np.lexsort((ids, d))[: self.k]
        self.ids, self.distances = ids[order], d[order]

    @property
    def full(self) -> bool:
        """Whether k rows have been found."""
        return len(self.ids) == self.k

    @property
    def radius(self) -> float:
        """The k-th distance found (the stopping bound once :attr:`full`)."""
        return float(self.distances[-1])

    def hits(self, session: Session, store: Store) -> list[Hit]:
        """The rows found, read whole by their ids (with the result's cost and E_max for
        computed movements), as hits in order of distance."""
        if not len(self.ids):
            return []
        statement = select(*store.columns)
        if store.target == "computed":
            statement = statement.add_columns(
                *(
                    select(column)
                    .where(Result.id == Feature.result_id)
                    .scalar_subquery()
                    .label(name)
                    for name, column in (("cost", Result.cost), ("emax", Result.emax))
                )
            )
        pairs = self.pairs()
        ids = [i for i, _ in pairs]
        rows = {row.id: row for row in session.execute(statement.where(store.table.id.in_(ids)))}
        return [_hit(rows[i], d, store.target) for i, d in pairs]

    def pairs(self) -> list[tuple[int, float]]:
        """The ids and distances found, nearest first."""
        return [(int(i), float(d)) for i, d in zip(self.ids, self.distances, strict=True)]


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
