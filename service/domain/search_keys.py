"""Fitted search keys: a principal-component projection per signature, versioned, rebuilt
in the background when it drifts (the search side is ``service.domain.search``).

The key of a stored vector must be a lower bound of d_AB for the search to stay exact; the
distance in any orthonormal projection of the coefficients is one. The leading coefficients
(key version 0) are such a projection but a loose one; the leading principal components of
the stored vectors of one signature capture the most variance that 8 orthonormal directions
can, so their distances are closer to d_AB and the KNN stream stops sooner.

**Fit** (:func:`fit_projection`). From a sample of the signature's rows (at most
:data:`SAMPLE_ROWS`): for each candidate prefix order L (from the version-0 key's leading
coefficients up to :data:`KEY_ORDER_MAX` and the order of 99 % of the sample) the variance
the key leaves out is the variance of the coefficients past L plus the variance of the
prefix past its first :data:`~service.domain.search.KEY_SIZE` principal components; L is the
smallest order within 10 % of the least such residual (a lower L serves queries of lower
order). The key keeps the fewest components (2 to 8) that leave at most
:data:`KEY_RESIDUAL` of the variance out. The projection stores the prefix order, the mean
and the components (``SearchProjection``, a new version in state ``building``).

**Rebuild** (:func:`rekey`). The rows of order >= L get ``knn_key = components @ (prefix -
mean)`` and the new ``key_version`` in batches of :data:`REKEY_BATCH`, each its own
transaction; rows of an older fitted version with a lower order return to version 0. Then
the version becomes ``active`` and the older ones ``retired``; when more than
:data:`REINDEX_FRACTION` of the rows got new keys, ``REINDEX INDEX CONCURRENTLY`` rebuilds
the GiST index (its pages were split for the old keys; queries go on meanwhile). A query
streams every key version in use (0, building, active) separately, so answers stay exact
during a rebuild and for rows inserted since (they are on version 0 until the next
refresh).

**When** (:func:`refresh`). A signature with at least :data:`MIN_ROWS` rows and no
projection is fitted; one with an active projection is refitted when its rows have grown
:data:`DRIFT_GROWTH` times since the fit or the variance the active key captures on a fresh
sample has fallen by :data:`DRIFT_CAPTURE` (of the total) since the fit; otherwise only the
rows still on version 0 are keyed. ``python -m service.domain.search_keys --loop 600`` runs
:func:`refresh_all` every 10 minutes in the background (a worker's side process, a cron
job or a compose service); ``--force`` refits now.

After each fit the recall of ``method: approximate`` against the exact indexed answer is
measured on :data:`RECALL_QUERIES` stored vectors (their own result left out) and stored
with the projection; the API reports it with approximate answers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np
from sqlalchemy import and_, case, func, insert, select, tablesample, text, update
from sqlalchemy.orm import Session

from service.core.db import get_engine, session_scope
from service.core.tables import Feature, SearchProjection
from service.domain.features import order_at, order_of, parse_signature, per_coordinate
from service.domain.search import (
    KEY_SIZE,
    PURPOSES,
    KeySpace,
    SearchFilters,
    key_lead,
    key_spaces,
    nearest,
)

__all__ = [
    "MIN_ROWS",
    "SAMPLE_ROWS",
    "KEY_ORDER_MAX",
    "KEY_RESIDUAL",
    "REKEY_BATCH",
    "REINDEX_FRACTION",
    "DRIFT_GROWTH",
    "DRIFT_CAPTURE",
    "RECALL_QUERIES",
    "KEY_LOW_ORDER",
    "LOW_COMPONENTS",
    "FEATURE_FIELDS",
    "store_features",
    "feature_row",
    "fit_projection",
    "rekey",
    "measure_recall",
    "refresh",
    "refresh_all",
    "refresh_locked",
    "main",
]

#: Rows of a signature before a projection is fitted.
MIN_ROWS = 1000
#: Rows sampled for a fit.
SAMPLE_ROWS = 20_000
#: Highest prefix order a key reads.
KEY_ORDER_MAX = 10
#: Order the first components of a fitted key read at most (a query of that order or more
#: uses the index; each component reads the leading coefficients up to its order).
KEY_LOW_ORDER = 2
#: Components of a fitted key that read only the coefficients up to :data:`KEY_LOW_ORDER`.
LOW_COMPONENTS = 2
#: Variance fraction a fitted key may leave out: it has the fewest components (2 to
#: KEY_SIZE) that capture the rest (an R-tree prunes better in fewer dimensions; at 2e5
#: bench rows 4 components halved the p50 of 8 with the same rows read).
KEY_RESIDUAL = 5e-3
#: Rows per transaction of a rebuild.
REKEY_BATCH = 5000
#: Fraction of a signature's rows re-keyed above which the GiST index is rebuilt.
REINDEX_FRACTION = 0.2
#: Growth of the stored rows since the fit that triggers a refit.
DRIFT_GROWTH = 2.0
#: Drop of the captured variance fraction (fresh sample vs fit) that triggers a refit.
DRIFT_CAPTURE = 0.05
#: Stored vectors used as queries to measure the recall of ``method: approximate`` and the
#: rows an exact stream needs (their 95th percentile sizes the first round of unfiltered
#: queries: 200 queries keep it within a few rows from one fit to the next).
RECALL_QUERIES = 200
#: Name of the advisory lock :func:`refresh_locked` holds (one rebuild at a time).
REFRESH_LOCK = "armopt-search-keys-refresh"
#: The columns :func:`store_features` writes (attribute names of ``Feature``).
FEATURE_FIELDS = (
    "result_id",
    "job_id",
    "kind",
    "signature",
    "order",
    "vector",
    "boundary",
    "endpoints",
    "label",
    "model",
    "cost_type",
    "purpose",
)
JSON_FIELDS = {"vector", "boundary", "endpoints"}


def _count(session: Session, signature: str, kind: str) -> int:
    return int(
        session.scalar(
            select(func.count())
            .select_from(Feature)
            .where(Feature.signature == signature, Feature.kind == kind)
        )
        or 0
    )


def _sample(session: Session, signature: str, kind: str, size: int) -> list[list[float]]:
    """Up to ``size`` vectors of the signature, drawn at random (on PostgreSQL from a
    sample of the table's pages when the signature has many more rows)."""
    total = _count(session, signature, kind)
    table: Any = Feature.__table__
    if session.get_bind().dialect.name == "postgresql" and total > 4 * size:
        table = tablesample(table, func.system(min(100.0, 400.0 * size / total)))
    statement = (
        select(table.c.vector)
        .where(table.c.signature == signature, table.c.kind == kind)
        .order_by(func.random())
        .limit(size)
    )
    return [list(v) for v in session.scalars(statement)]


def _captured(prefix: np.ndarray, components: np.ndarray, mean: np.ndarray) -> float:
    """Fraction of the prefix variance the components capture."""
    centred = prefix - mean
    total = float(np.sum(centred**2))
    return float(np.sum((centred @ components.T) ** 2)) / total if total > 0 else 1.0


def _nested(
    full: np.ndarray, per: int, low: int, components: int, total: float
) -> tuple[np.ndarray, list[int]]:
    """Orthonormal key directions in the space of the first ``per`` coefficients of each
    coordinate, nested: at most :data:`LOW_COMPONENTS` principal components of the first
    ``low`` coefficients (zero weights past them, so that a query of that order has them),
    then principal components of the rest of the prefix, orthogonal to those; as many in
    all as ``components`` (the unconstrained count), one more if that leaves more than
    :data:`KEY_RESIDUAL` of ``total`` out (at most :data:`~service.domain.search.KEY_SIZE`).
    Returns the directions and the coefficients per coordinate each reads."""
    rows, n = full.shape[0], full.shape[1]
    head = full[:, :, :low].reshape(rows, -1)
    _, sv_low, vt_low = np.linalg.svd(head - head.mean(axis=0), full_matrices=False)
    left_low = np.sum(sv_low**2) - np.cumsum(sv_low**2)
    first = next(
        (d for d in range(1, LOW_COMPONENTS + 1) if left_low[d - 1] <= KEY_RESIDUAL * total),
        LOW_COMPONENTS,
    )
    first = min(first, components, vt_low.shape[0])
    low_dirs = np.zeros((first, n, per))
    low_dirs[:, :, :low] = vt_low[:first].reshape(first, n, low)
    low_dirs = low_dirs.reshape(first, -1)
    prefix = full[:, :, :per].reshape(rows, -1)
    centred = prefix - prefix.mean(axis=0)
    rest = centred - (centred @ low_dirs.T) @ low_dirs
    _, sv, vt = np.linalg.svd(rest, full_matrices=False)
    captured = float(np.sum((centred @ low_dirs.T) ** 2)) / rows

    def leaves(more: int) -> float:
        return cast("float", total - captured - float(np.sum(sv[:more] ** 2)) / rows)

    more = min(max(0, components - first), len(sv))
    while first + more < KEY_SIZE and more < len(sv) and leaves(more) > KEY_RESIDUAL * total:
        more += 1
    upper = vt[:more] - (vt[:more] @ low_dirs.T) @ low_dirs  # orthogonal to rounding
    if more:
        q = np.linalg.qr(upper.T)[0].T
        upper = q * np.sign(np.sum(q * upper, axis=1))[:, None]
    directions = np.vstack([low_dirs, upper])
    return directions, [low] * first + [per] * more


def fit_projection(
    session: Session,
    signature: str,
    kind: str,
    *,
    sample: int = SAMPLE_ROWS,
    order: int | None = None,
    components: int | None = None,
) -> SearchProjection | None:
    """A new projection version (state ``building``) fitted on a sample of the stored rows;
    ``order`` forces the prefix order. ``None`` when too few rows have the key's
    coefficients."""
    p = parse_signature(signature)
    n, basis = p["n"], p["basis"]
    lowest = key_lead(n)
    vectors = [v for v in _sample(session, signature, kind, sample) if len(v) // n >= lowest]
    pers = np.asarray([len(v) // n for v in vectors])
    if len(vectors) < 4 * KEY_SIZE:
        return None
    top = min(int(np.percentile(pers, 1)), per_coordinate(basis, KEY_ORDER_MAX))
    if order is not None:
        top = min(top, per_coordinate(basis, order))
    full = np.asarray(
        [
            np.reshape(v, (n, -1))[:, :top]
            for v, per in zip(vectors, pers, strict=True)
            if per >= top
        ]
    )
    var = full.var(axis=0)  # (n, top)
    residual: dict[int, float] = {}
    for per in range(lowest if order is None else top, top + 1):
        if order_at(basis, per) is None:
            continue
        prefix = full[:, :, :per].reshape(len(full), -1)
        eig = np.linalg.svd(prefix - prefix.mean(axis=0), compute_uv=False) ** 2 / len(full)
        residual[per] = float(var[:, per:].sum() + eig[KEY_SIZE:].sum())
    if not residual:
        return None
    least = min(residual.values())
    per = min(q for q, r in residual.items() if r <= 1.1 * least + 1e-300)
    prefix = full[:, :, :per].reshape(len(full), -1)
    mean = prefix.mean(axis=0)
    _, sv, vt = np.linalg.svd(prefix - mean, full_matrices=False)
    if components is None:  # the fewest that leave at most KEY_RESIDUAL of the variance out
        total = float(var.sum())
        left = total - np.cumsum(sv**2 / len(full))
        components = next(
            (
                d
                for d in range(2, KEY_SIZE + 1)
                if d <= len(left) and left[d - 1] <= KEY_RESIDUAL * total
            ),
            KEY_SIZE,
        )
    directions = vt[: min(components, vt.shape[0])]
    orders = [per] * len(directions)
    low = per_coordinate(basis, KEY_LOW_ORDER)
    if low < per:  # nested, unless that needs more components
        nested, nested_orders = _nested(full, per, low, components, float(var.sum()))
        if len(nested) <= len(directions):
            directions, orders = nested, nested_orders
    prefix_order = order_of(signature, n * per)
    version = (
        int(
            session.scalar(
                select(func.max(SearchProjection.version)).where(
                    SearchProjection.signature == signature, SearchProjection.kind == kind
                )
            )
            or 0
        )
        + 1
    )
    projection = SearchProjection(
        signature=signature,
        kind=kind,
        version=version,
        prefix_order=prefix_order,
        mean=mean.tolist(),
        components=directions.tolist(),
        component_orders=[order_of(signature, n * o) for o in orders],
        recall=None,
        state="building",
        fit={
            "sample_rows": len(full),
            "stored_rows": _count(session, signature, kind),
            "captured": _captured(prefix, directions, mean),
            "total_variance": float(var.sum()),
            "residual_variance": {str(q): r for q, r in residual.items()},
        },
    )
    session.add(projection)
    session.flush()
    return projection


def rekey(url: str, projection_id: int, batch: int = REKEY_BATCH) -> int:
    """Write the keys of ``projection_id`` into every row that can carry them, in batches,
    then make it the active version; returns the rows keyed."""
    with session_scope(url) as session:
        projection = session.get(SearchProjection, projection_id)
        assert projection is not None
        signature, kind, version = projection.signature, projection.kind, projection.version
        p = parse_signature(signature)
        space = KeySpace.of(projection, p["basis"], p["n"])
        lowest_order = projection.prefix_order
    where = (Feature.signature == signature, Feature.kind == kind)
    with session_scope(url) as session:
        lo, hi = session.execute(
            select(func.min(Feature.id), func.max(Feature.id)).where(*where)
        ).one()
    done, keyed = 0, []
    # Ranges of ids, the only condition of the WHERE clause (the others choose which
    # vectors to read): with them there, the generic plan of the prepared statement
    # scanned the whole GiST index for every batch (key_version <> v is a GiST operator).
    due = and_(*where, Feature.key_version != version, Feature.order >= lowest_order)
    for start in range(lo or 0, (hi or -1) + 1, batch):
        with session_scope(url) as session:
            rows = session.execute(
                select(Feature.id, case((due, Feature.vector)).label("vector")).where(
                    Feature.id >= start, Feature.id < start + batch
                )
            ).all()
            rows = [row for row in rows if row.vector is not None]
            if rows:
                _write_keys(session, space, rows)
                done += len(rows)
                keyed += [row.id for row in rows]
    with session_scope(url) as session:
        postgres = session.get_bind().dialect.name == "postgresql"
    filled = _fill_key_table(url, projection_id) if postgres else None
    if filled is not None:  # the table has every row keyed so far (and later inserts)
        keyed = []
    with session_scope(url) as session:
        if postgres:  # no insert holds a key of an older version from here on
            _lock(session, signature, kind, shared=False)
        late = session.execute(
            select(Feature.id, Feature.vector).where(
                *where,
                Feature.key_version.not_in((0, version)),
                Feature.order >= lowest_order,
            )
        ).all()
        if late:  # inserted with the active key while the batches ran
            _write_keys(session, space, late)
            done += len(late)
            keyed += [row.id for row in late]
        if postgres:
            _add_keys(session, projection_id, keyed, filled)
        stale = (*where, Feature.key_version.not_in((0, version)), Feature.order < lowest_order)
        if postgres:
            # the triggers give them back their leading-coefficient key (version 0)
            session.execute(update(Feature).where(*stale).values(vector=Feature.vector))
        else:
            session.execute(update(Feature).where(*stale).values(key_version=0))
        session.execute(
            update(SearchProjection)
            .where(
                SearchProjection.signature == signature,
                SearchProjection.kind == kind,
                SearchProjection.version != version,
                SearchProjection.state != "retired",
            )
            .values(state="retired")
        )
        session.execute(
            update(SearchProjection)
            .where(SearchProjection.id == projection_id)
            .values(state="active")
        )
        if postgres:
            _drop_retired_key_tables(session, signature, kind)
        total = _count(session, signature, kind)
    if postgres and done >= REINDEX_FRACTION * total:
        # the GiST pages were split for the old keys; rebuilt, they cluster the new ones
        with get_engine(url).connect() as connection:
            connection.execution_options(isolation_level="AUTOCOMMIT").execute(
                text("REINDEX INDEX CONCURRENTLY ix_features_knn")
            )
    return done


def _lock(session: Session, signature: str, kind: str, *, shared: bool) -> None:
    """The transaction's advisory lock on the keys of a signature (PostgreSQL): inserts
    take it shared, the switch of the active version exclusive."""
    name = func.hashtext(f"armopt-search-keys:{signature}:{kind}")
    lock = func.pg_advisory_xact_lock_shared if shared else func.pg_advisory_xact_lock
    session.execute(select(lock(name)))


#: The columns of ``search_keys`` (migration 0009), as :func:`store_features` and
#: :func:`_fill_key_table` copy them.
_COPY_KEYS = (
    "COPY search_keys (projection_id, feature_id, knn_key, label, model, cost_type, "
    "endpoints_cube) FROM STDIN"
)


def _key_table(projection_id: int) -> str:
    """The ``search_keys`` partition of a projection."""
    return f"search_keys_p{int(projection_id)}"


def _morton_order(keys: np.ndarray) -> np.ndarray:
    """Row order along a Z-order (Morton) curve of the keys: each component replaced by its
    rank, quantized to ``64 // components`` bits, the bits interleaved."""
    rows, dims = keys.shape
    bits = 64 // dims
    ranks = np.argsort(np.argsort(keys, axis=0, kind="stable"), axis=0, kind="stable")
    cells = (ranks * ((1 << bits) - 1) // max(1, rows - 1)).astype(np.uint64)
    code = np.zeros(rows, dtype=np.uint64)
    for bit in range(bits):
        for d in range(dims):
            code |= ((cells[:, d] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(bit * dims + d)
    return np.argsort(code, kind="stable")


def _fill_key_table(url: str, projection_id: int) -> int | None:
    """Create and fill the ``search_keys`` partition of a projection that has none ready:
    its rows (the features keyed with its version) written in Morton order of their keys,
    so that the GiST index, filled in that order, prunes well. Returns the highest feature
    id it read (rows above it are added under the exclusive lock by :func:`_add_keys`), or
    ``None`` when the partition was ready already.

    The highest id is read under the exclusive lock: no insert holding the shared lock is
    then under way, and :func:`store_features` draws its ids under the shared lock, so every
    row it inserts later has a higher id."""
    with session_scope(url) as session:
        projection = session.get(SearchProjection, projection_id)
        assert projection is not None
        if projection.key_table:
            return None
        _lock(session, projection.signature, projection.kind, shared=False)
        watermark = session.scalar(select(func.max(Feature.id)))
    with session_scope(url) as session:
        projection = session.get(SearchProjection, projection_id)
        assert projection is not None
        name = _key_table(projection_id)
        session.execute(
            text(
                f"CREATE TABLE IF NOT EXISTS {name} PARTITION OF search_keys "
                f"FOR VALUES IN ({int(projection_id)})"
            )
        )
        session.execute(text(f"TRUNCATE {name}"))
        rows = session.execute(
            text(
                "SELECT id, knn_key::text, label, model, cost_type, endpoints_cube::text "
                "FROM features WHERE signature = :signature AND kind = :kind "
                "AND key_version = :version AND knn_key IS NOT NULL AND id <= :watermark"
            ),
            {
                "signature": projection.signature,
                "kind": projection.kind,
                "version": projection.version,
                "watermark": watermark or 0,
            },
        ).all()
        if rows:
            keys = np.asarray([[float(v) for v in row[1].strip("()").split(",")] for row in rows])
            raw = session.connection().connection.driver_connection
            assert raw is not None
            with raw.cursor() as cursor, cursor.copy(_COPY_KEYS) as copy:
                for i in _morton_order(keys):
                    copy.write_row((projection_id, *rows[i]))
        # statistics now: without them the planner sorts the partition instead of a KNN scan
        session.execute(text(f"ANALYZE {name}"))
    return int(watermark or 0)


def _add_keys(session: Session, projection_id: int, ids: list[int], watermark: int | None) -> None:
    """Under the exclusive lock, before the projection becomes active (or after a top-up):
    write into its partition the keys of ``ids`` and of every row keyed with its version
    above ``watermark``, replacing older copies, and mark the partition ready."""
    projection = session.get(SearchProjection, projection_id)
    assert projection is not None
    session.execute(
        text(
            "INSERT INTO search_keys (projection_id, feature_id, knn_key, label, model, "
            "cost_type, endpoints_cube) SELECT :projection, id, knn_key, label, model, "
            "cost_type, endpoints_cube FROM features WHERE signature = :signature "
            "AND kind = :kind AND key_version = :version AND knn_key IS NOT NULL "
            "AND (id = ANY(CAST(:ids AS int[])) OR id > :watermark) "
            "ON CONFLICT (projection_id, feature_id) DO UPDATE SET knn_key = EXCLUDED.knn_key, "
            "label = EXCLUDED.label, model = EXCLUDED.model, cost_type = EXCLUDED.cost_type, "
            "endpoints_cube = EXCLUDED.endpoints_cube"
        ),
        {
            "projection": projection_id,
            "signature": projection.signature,
            "kind": projection.kind,
            "version": projection.version,
            "ids": ids,
            "watermark": watermark if watermark is not None else 2**31 - 1,
        },
    )
    name = _key_table(projection_id)
    if projection.key_table != name:
        projection.fit = {**projection.fit, "key_table": name}


def _drop_retired_key_tables(session: Session, signature: str, kind: str) -> None:
    """Drop the partitions of the retired projections of a signature (no row has their
    key version any more, so no stream reads them)."""
    retired = session.execute(
        select(SearchProjection).where(
            SearchProjection.signature == signature,
            SearchProjection.kind == kind,
            SearchProjection.state == "retired",
        )
    ).scalars()
    for projection in retired:
        if projection.key_table:
            session.execute(text(f"DROP TABLE IF EXISTS {_key_table(projection.id)}"))
            projection.fit = {k: v for k, v in projection.fit.items() if k != "key_table"}


def _cube_text(values: Any) -> str:
    return "(" + ", ".join(repr(float(v)) for v in values) + ")"


def store_features(session: Session, rows: Sequence[Mapping[str, Any]]) -> int:
    """Insert feature rows (mappings with the :data:`FEATURE_FIELDS` of
    :class:`~service.core.tables.Feature`) in the session's transaction; returns their number.

    On PostgreSQL the keys are computed here, vectorized per signature, kind and length:
    the active fitted key (``knn_key``, ``key_version``) for rows that have its
    coefficients, else the leading coefficients (version 0), with the end points' cube;
    the rows then go in by one ``COPY``, and the insert trigger, which keys rows that come
    without a key, is skipped. Elsewhere one executemany ``INSERT``. A row without a
    ``purpose`` is a user movement's."""
    if not rows:
        return 0
    rows = [{"purpose": "user", **r} for r in rows]
    session.flush()  # the results and jobs the rows refer to
    table: Any = Feature.__table__
    if session.get_bind().dialect.name != "postgresql":
        values = [{_column(f): r[f] for f in FEATURE_FIELDS} for r in rows]
        session.execute(insert(table), values)
        return len(rows)
    keys: list[str | None] = [None] * len(rows)
    versions = [0] * len(rows)
    groups: dict[tuple[str, str, int], list[int]] = {}
    for i, row in enumerate(rows):
        groups.setdefault((row["signature"], row["kind"], len(row["vector"])), []).append(i)
    spaces: dict[tuple[str, str], list[KeySpace]] = {}
    for signature, kind, _ in groups:
        if (signature, kind) not in spaces:
            _lock(session, signature, kind, shared=True)
            in_use = key_spaces(session, signature, kind)
            spaces[signature, kind] = [s for s in in_use[1:] if s.active][-1:] + in_use[:1]
    for (signature, kind, size), members in groups.items():
        per = size // parse_signature(signature)["n"]
        space = next((s for s in spaces[signature, kind] if s.per <= per), None)
        if space is None:
            continue  # shorter than any key: the trigger leaves it unkeyed
        found = space.keys(np.asarray([rows[i]["vector"] for i in members], dtype=float))
        for i, key in zip(members, found.tolist(), strict=True):
            keys[i], versions[i] = _cube_text(key), space.version
    # ids drawn under the shared locks (see _fill_key_table), so that the keys can be copied
    ids = session.scalars(
        text(
            "SELECT nextval(pg_get_serial_sequence('features', 'id')) FROM generate_series(1, :n)"
        ),
        {"n": len(rows)},
    ).all()
    ends = [
        _cube_text(row["endpoints"])
        if keys[i] and row["endpoints"] and len(row["endpoints"]) <= 100
        else None
        for i, row in enumerate(rows)
    ]
    columns = [_column(f) for f in FEATURE_FIELDS]
    statement = (
        f"COPY features (id, {', '.join(columns)}, knn_key, endpoints_cube, key_version) FROM STDIN"
    )
    raw = session.connection().connection.driver_connection
    assert raw is not None
    with raw.cursor() as cursor, cursor.copy(statement) as copy:
        for i, row in enumerate(rows):
            copy.write_row(
                (
                    ids[i],
                    *(
                        json.dumps(row[f]) if f in JSON_FIELDS and row[f] is not None else row[f]
                        for f in FEATURE_FIELDS
                    ),
                    keys[i],
                    ends[i],
                    versions[i],
                )
            )
    tables = {
        (signature, kind, s.version): s.projection_id
        for (signature, kind), in_use in spaces.items()
        for s in in_use
        if s.key_table
    }
    copies = [
        (tables[row["signature"], row["kind"], versions[i]], ids[i], keys[i], i)
        for i, row in enumerate(rows)
        if (row["signature"], row["kind"], versions[i]) in tables
    ]
    if copies:  # the active key's partition, in the order the rows came (see _fill_key_table)
        with raw.cursor() as cursor, cursor.copy(_COPY_KEYS) as copy:
            for projection_id, feature_id, key, i in copies:
                labels = (rows[i]["label"], rows[i]["model"], rows[i]["cost_type"])
                copy.write_row((projection_id, feature_id, key, *labels, ends[i]))
    return len(rows)


def _column(field: str) -> str:
    return "expansion_order" if field == "order" else field


def feature_row(feature: Feature) -> dict[str, Any]:
    """The mapping :func:`store_features` takes of a (transient) feature object."""
    return {f: getattr(feature, f) for f in FEATURE_FIELDS}


def _write_keys(session: Session, space: KeySpace, rows: Sequence[Any]) -> None:
    """Keys and version of one batch of rows (the cube only exists on PostgreSQL)."""
    ids = [row.id for row in rows]
    if session.get_bind().dialect.name != "postgresql":
        session.execute(
            update(Feature).where(Feature.id.in_(ids)).values(key_version=space.version)
        )
        return
    by_size: dict[int, list[int]] = {}
    for i, row in enumerate(rows):
        by_size.setdefault(len(row.vector), []).append(i)
    keys = np.empty(
        (len(rows), KEY_SIZE if space.components is None else space.components.shape[0])
    )
    for members in by_size.values():
        keys[members] = space.keys(np.asarray([rows[i].vector for i in members], dtype=float))
    session.execute(
        text(
            "UPDATE features SET knn_key = CAST(r.key AS cube), key_version = :version "
            "FROM (SELECT unnest(CAST(:ids AS int[])) AS id, "
            "unnest(CAST(:keys AS text[])) AS key) AS r WHERE features.id = r.id"
        ),
        {
            "version": space.version,
            "ids": ids,
            "keys": ["(" + ", ".join(repr(float(v)) for v in key) + ")" for key in keys],
        },
    )


def measure_recall(
    url: str, signature: str, kind: str, k: int = 10, queries: int = RECALL_QUERIES
) -> dict[str, Any] | None:
    """Recall@k of ``method: approximate`` against the exact indexed answer, on stored
    vectors of the signature as queries (their own result left out), stored with the
    active projection. PostgreSQL only (elsewhere approximate is the exact scan)."""
    with session_scope(url) as session:
        if session.get_bind().dialect.name != "postgresql":
            return None
        sample = session.execute(
            select(Feature.vector, Feature.result_id)
            .where(Feature.signature == signature, Feature.kind == kind)
            .order_by(func.random())
            .limit(queries)
        ).all()
    found, needed = 0, []
    for vector, result_id in sample:
        with session_scope(url) as session:
            filters = SearchFilters(exclude_result=result_id, include=PURPOSES)
            exact = nearest(session, signature, kind, vector, k, filters, "index")
            approx = nearest(session, signature, kind, vector, k, filters, "approximate")
        found += len({h.feature_id for h in exact.hits} & {h.feature_id for h in approx.hits})
        if exact.rows_needed is not None:
            needed.append(exact.rows_needed)
    recall: dict[str, Any] = {
        "k": k,
        "queries": len(sample),
        "recall": found / max(1, k * len(sample)),
    }
    if needed:  # the first round of unfiltered queries (KeySpace.first_rows)
        recall["rows_needed_p95"] = float(np.percentile(needed, 95))
    with session_scope(url) as session:
        session.execute(
            update(SearchProjection)
            .where(
                SearchProjection.signature == signature,
                SearchProjection.kind == kind,
                SearchProjection.state == "active",
            )
            .values(recall=recall)
        )
    return recall


def _unkeyed(session: Session, active: SearchProjection) -> bool:
    """Whether a row that can carry the active key has another (inserted by a path that
    left it to the trigger: version 0); one probe of the GiST index, not a scan."""
    found = session.scalar(
        select(Feature.id)
        .where(
            Feature.signature == active.signature,
            Feature.kind == active.kind,
            Feature.key_version != active.version,
            Feature.order >= active.prefix_order,
        )
        .limit(1)
    )
    return found is not None


def refresh(url: str, signature: str, kind: str, *, force: bool = False) -> dict[str, Any]:
    """Fit, refit or top up the keys of one signature by the rules of the module
    docstring; returns what was done and why."""
    with session_scope(url) as session:
        count = _count(session, signature, kind)
        active = session.scalars(
            select(SearchProjection).where(
                SearchProjection.signature == signature,
                SearchProjection.kind == kind,
                SearchProjection.state == "active",
            )
        ).first()
        reason = None
        if force:
            reason = "forced"
        elif active is None:
            reason = "no fitted key" if count >= MIN_ROWS else None
        elif count >= DRIFT_GROWTH * active.fit["stored_rows"]:
            reason = f"rows grew from {active.fit['stored_rows']} to {count}"
        else:
            p = parse_signature(signature)
            space = KeySpace.of(active, p["basis"], p["n"])
            vectors = [
                v
                for v in _sample(session, signature, kind, SAMPLE_ROWS // 4)
                if len(v) // p["n"] >= space.per
            ]
            if vectors:
                prefix = np.asarray(
                    [np.reshape(v, (p["n"], -1))[:, : space.per].ravel() for v in vectors]
                )
                assert space.components is not None
                now = _captured(prefix, space.components, prefix.mean(axis=0))
                if now < active.fit["captured"] - DRIFT_CAPTURE:
                    reason = (
                        f"captured variance fell from {active.fit['captured']:.3f} to {now:.3f}"
                    )
        if reason is None and active is None:
            return {
                "signature": signature,
                "kind": kind,
                "rows": count,
                "action": "none",
                "reason": f"fewer than {MIN_ROWS} rows",
            }
        postgres = session.get_bind().dialect.name == "postgresql"
        sorted_keys = not postgres or active is None or active.key_table is not None
        if reason is None and active is not None and sorted_keys and not _unkeyed(session, active):
            return {
                "signature": signature,
                "kind": kind,
                "rows": count,
                "version": active.version,
                "action": "none",
                "reason": "every row that can carry the active key has it",
            }
        projection = fit_projection(session, signature, kind) if reason else active
        if projection is None:
            return {
                "signature": signature,
                "kind": kind,
                "rows": count,
                "action": "none",
                "reason": "too few rows with the key's leading coefficients",
            }
        projection_id, version = projection.id, projection.version
    started = time.perf_counter()
    keyed = rekey(url, projection_id)
    out = {
        "signature": signature,
        "kind": kind,
        "rows": count,
        "version": version,
        "action": "fit" if reason else "top-up",
        "reason": reason or ("new rows on version 0" if sorted_keys else "no key table"),
        "keyed": keyed,
        "seconds": round(time.perf_counter() - started, 1),
    }
    if reason:
        out["recall"] = measure_recall(url, signature, kind)
    return out


def refresh_all(url: str, *, force: bool = False) -> list[dict[str, Any]]:
    """:func:`refresh` of every stored signature and kind."""
    with session_scope(url) as session:
        pairs = session.execute(select(Feature.signature, Feature.kind).distinct()).all()
    return [refresh(url, sig, kind, force=force) for sig, kind in pairs]


def refresh_locked(url: str) -> list[dict[str, Any]] | None:
    """:func:`refresh_all` under a session advisory lock of the database, so that one
    rebuild runs at a time however many workers call it; ``None`` when another holds the
    lock. Only PostgreSQL has keys (elsewhere the search is the exact scan): ``[]``."""
    engine = get_engine(url)
    if engine.dialect.name != "postgresql":
        return []
    with engine.connect() as connection:
        name = func.hashtext(REFRESH_LOCK)
        if not connection.execute(select(func.pg_try_advisory_lock(name))).scalar_one():
            return None
        connection.commit()
        try:
            return refresh_all(url)
        finally:
            connection.execute(select(func.pg_advisory_unlock(name)))
            connection.commit()


def main(argv: list[str] | None = None) -> int:
    """``python -m service.domain.search_keys [--signature S --kind K] [--force] [--loop
    SECONDS]``."""
    from service.core.config import get_settings

    parser = argparse.ArgumentParser(
        prog="python -m service.domain.search_keys", description="Fit and rebuild the search keys."
    )
    parser.add_argument("--database-url", default=None, help="default ARMOPT_DATABASE_URL")
    parser.add_argument("--signature", help="one signature (default: all stored)")
    parser.add_argument("--kind", default="joint")
    parser.add_argument("--force", action="store_true", help="refit now")
    parser.add_argument(
        "--loop", type=float, default=0.0, help="run again every LOOP seconds (0: once)"
    )
    args = parser.parse_args(argv)
    url = args.database_url or get_settings().database_url
    while True:
        reports = (
            [refresh(url, args.signature, args.kind, force=args.force)]
            if args.signature
            else refresh_all(url, force=args.force)
        )
        for report in reports:
            print(report, flush=True)
        if args.loop <= 0:
            return 0
        time.sleep(args.loop)


if __name__ == "__main__":
    sys.exit(main())
