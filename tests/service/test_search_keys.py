"""Fitted search keys (``service.domain.search_keys``): the indexed search stays identical to a
numpy reference computed here with fitted keys, mixed key versions (rows inserted after a
fit, a rebuild half done) and filters; the fitted key prunes more than the leading
coefficients; the refit rules; ``method: approximate`` and its measured recall."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from sqlalchemy import func, select, text, update

from service.core.db import session_scope
from service.core.tables import Feature, SearchProjection
from service.domain import search_keys
from service.domain.features import space_signature
from service.domain.search import (
    APPROX_ROWS,
    KEY_SIZE,
    SearchFilters,
    key_spaces,
    nearest,
    query_space,
)
from tests.service.conftest import Stack
from tests.service.test_search import _insert

#: The empty filter set (no model, cost, label or end-point filter).
NO_FILTERS = SearchFilters()


def _vectors(rng: np.random.Generator, rows: int, order: int) -> np.ndarray:
    """Vectors of 2 coordinates: a 5-dimensional family whose variance is spread over all
    orders (slowly decaying coefficients, where the leading ones make a poor key) plus
    small noise, truncated to ``order``."""
    scale = (1.0 + np.arange(21)) ** -0.25
    mixing = np.random.default_rng(0).normal(size=(5, 2, 21)) * scale
    latent = rng.normal(size=(rows, 5))
    full = np.einsum("rl,lck->rck", latent, mixing) + 0.002 * rng.normal(size=(rows, 2, 21))
    return full[:, :, : order + 1].reshape(rows, -1)


def _reference(rows: list[dict[str, Any]], query: np.ndarray, k: int, keep=lambda r: True):
    """Nearest by d_AB on the common leading coefficients, ties by id."""
    out = []
    for r in rows:
        if not keep(r):
            continue
        per = min(len(r["vector"]), len(query)) // 2
        a = r["vector"].reshape(2, -1)[:, :per]
        b = query.reshape(2, -1)[:, :per]
        out.append((float(np.sqrt(np.sum((a - b) ** 2))), r["id"], r["job_id"]))
    return [(job, d) for d, _, job in sorted(out)[:k]]


def _check(
    stack: Stack,
    sig: str,
    rows: list,
    query: np.ndarray,
    k: int = 10,
    filters: SearchFilters = NO_FILTERS,
    keep=lambda r: True,
) -> int:
    postgres = stack.settings.database_url.startswith("postgresql")
    want = _reference(rows, query, k, keep)
    with session_scope(stack.settings.database_url) as session:
        out = nearest(session, sig, "joint", query.tolist(), k, filters)
    assert out.method == ("index" if postgres else "exact")
    assert [h.job_id for h in out.hits] == [w[0] for w in want]
    np.testing.assert_allclose([h.distance for h in out.hits], [w[1] for w in want], rtol=1e-12)
    return out.rows_read


def _key_table(url: str, sig: str) -> tuple[str | None, dict[int, str], dict[int, str]]:
    """The active projection's partition name, its keys by feature id, and the keys of the
    features with the active version (PostgreSQL)."""
    with session_scope(url) as session:
        active = session.scalars(
            select(SearchProjection).where(
                SearchProjection.signature == sig, SearchProjection.state == "active"
            )
        ).one()
        name = active.fit.get("key_table")
        table = dict(
            session.execute(
                text("SELECT feature_id, knn_key::text FROM search_keys WHERE projection_id = :p"),
                {"p": active.id},
            ).all()
        )
        features = dict(
            session.execute(
                text(
                    "SELECT id, knn_key::text FROM features WHERE signature = :s "
                    "AND key_version = :v"
                ),
                {"s": sig, "v": active.version},
            ).all()
        )
    return name, table, features


@pytest.fixture(scope="module")
def fitted(stack: Stack) -> dict[str, Any]:
    """A signature of 600 rows (orders 20, 10 and 2) with a fitted key version 1."""
    sig = space_signature("jacobi", 8, 2)
    rows = []
    for order, count in ((20, 480), (10, 100), (2, 20)):
        rows += _insert(
            stack, sig, _vectors(np.random.default_rng(order), count, order), f"fit{order}"
        )
    report = search_keys.refresh(stack.settings.database_url, sig, "joint", force=True)
    return {"sig": sig, "rows": rows, "report": report}


def test_fit_and_rekey(stack: Stack, fitted: dict[str, Any]) -> None:
    report = fitted["report"]
    assert report["action"] == "fit" and report["version"] == 1
    assert report["keyed"] == 580  # all but the 20 rows of order 2 (below the key)
    with session_scope(stack.settings.database_url) as session:
        projection = session.scalars(
            select(SearchProjection).where(SearchProjection.signature == fitted["sig"])
        ).one()
        components = np.asarray(projection.components)
        versions = dict(
            session.execute(
                select(Feature.key_version, func.count())
                .where(Feature.signature == fitted["sig"])
                .group_by(Feature.key_version)
            ).all()
        )
        spaces = key_spaces(session, fitted["sig"], "joint")
    assert projection.state == "active" and 2 <= projection.prefix_order <= 10
    # a 5-dimensional family: 5 components (of at most 8) capture all but the noise
    assert components.shape[0] == 5 <= KEY_SIZE
    np.testing.assert_allclose(components @ components.T, np.eye(5), atol=1e-12)
    assert projection.fit["captured"] > 1 - search_keys.KEY_RESIDUAL
    assert versions == {1: 580, 0: 20}
    assert [s.version for s in spaces] == [0, 1]
    if stack.settings.database_url.startswith("postgresql"):
        name, table, features = _key_table(stack.settings.database_url, fitted["sig"])
        assert name == f"search_keys_p{projection.id}" and spaces[1].key_table
        assert table == features and len(table) == 580  # every key, identical


def test_morton_order() -> None:
    """A 2 x 2 grid in Z order, and rank quantization: the order of a stretched copy."""
    grid = np.asarray([[1.0, 1.0], [0.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    assert search_keys._morton_order(grid).tolist() == [1, 3, 2, 0]
    rng = np.random.default_rng(4)
    keys = rng.normal(size=(500, 4))
    order = search_keys._morton_order(keys)
    assert sorted(order.tolist()) == list(range(500))
    stretched = keys * [1e3, 1.0, 1e-3, 5.0] + 7.0
    assert search_keys._morton_order(stretched).tolist() == order.tolist()
    # neighbours along the curve are near: mean step far below the mean pair distance
    steps = np.linalg.norm(np.diff(keys[order], axis=0), axis=1).mean()
    pairs = np.linalg.norm(keys[:250] - keys[250:], axis=1).mean()
    assert steps < 0.5 * pairs


def test_fitted_keys_stay_exact_and_prune_more(stack: Stack, fitted: dict[str, Any]) -> None:
    rows, sig = fitted["rows"], fitted["sig"]
    rng = np.random.default_rng(3)
    read = []
    for i in (3, 200, 490, 590):
        for order in (20, 10):
            query = rows[i]["vector"].reshape(2, -1)
            query = np.pad(query, ((0, 0), (0, max(0, 21 - query.shape[1]))))[:, : order + 1]
            query = query.ravel() + 0.005 * rng.normal(size=2 * (order + 1))
            read.append(_check(stack, sig, rows, query))
    label = rows[0]["label"]
    start = rows[7]["endpoints"][:2]
    _check(
        stack,
        sig,
        rows,
        rows[7]["vector"],
        5,
        SearchFilters(label=label, start=start, tolerance=0.3),
        lambda r: (
            r["label"] == label
            and all(s - 0.3 <= e <= s + 0.3 for s, e in zip(start, r["endpoints"][:2], strict=True))
        ),
    )
    if stack.settings.database_url.startswith("postgresql"):
        assert max(read) < len(rows) / 2  # the streams stopped early
    # pruning power: rows whose key distance is within the 10th d_AB must be read
    with session_scope(stack.settings.database_url) as session:
        leading, fitted_key = key_spaces(session, sig, "joint")
    full = np.asarray([r["vector"] for r in rows if len(r["vector"]) == 42])
    for i in (3, 200, 400):
        query = rows[i]["vector"] + 0.005 * rng.normal(size=42)
        kth = np.sort(np.linalg.norm(full - query, axis=1))[9]
        must = [
            int(
                np.sum(np.linalg.norm(space.keys(full) - space.keys(query[None, :]), axis=1) <= kth)
            )
            for space in (leading, fitted_key)
        ]
        assert must[1] < must[0] / 2, must


@pytest.mark.slow
def test_rows_needed_and_the_first_round(stack: Stack, fitted: dict[str, Any]) -> None:
    """``rows_needed`` is the count of stream rows within the k-th distance (plus one),
    recomputed here from numpy keys; the refit stores its 95th percentile and unfiltered
    queries read that many rows in their first round, filtered ones ``max(2 k, 16)``."""
    url, rows, sig = stack.settings.database_url, fitted["rows"], fitted["sig"]
    by_id = {r["id"]: r for r in rows}
    query = rows[40]["vector"] + 0.004
    with session_scope(url) as session:
        out = nearest(session, sig, "joint", query.tolist(), 10)
        versions = dict(
            session.execute(
                select(Feature.id, Feature.key_version).where(Feature.signature == sig)
            ).all()
        )
        spaces = key_spaces(session, sig, "joint")
    if not url.startswith("postgresql"):
        assert out.method == "exact" and out.rows_needed is None
        return
    radius = out.hits[-1].distance * (1 + 1e-9)
    counts = []
    for space in spaces:
        keyed = [
            by_id[i]["vector"]
            for i, v in versions.items()
            if v == space.version and len(by_id[i]["vector"]) // 2 >= space.per
        ]
        if keyed:
            point = space.key(query_space(sig, query.tolist()))
            keys = np.asarray([space.keys(np.asarray([v]))[0] for v in keyed])
            counts.append(int(np.sum(np.linalg.norm(keys - point, axis=1) <= radius)))
    assert out.rows_needed == max(counts) + 1 and 1 < out.rows_needed < 580
    recall = search_keys.measure_recall(url, sig, "joint")
    assert recall is not None and 1 <= recall["rows_needed_p95"] <= 581
    with session_scope(url) as session:  # plant a larger first round than any query needs
        session.execute(
            update(SearchProjection)
            .where(SearchProjection.signature == sig, SearchProjection.state == "active")
            .values(recall={**recall, "rows_needed_p95": 150.0})
        )
    try:
        plain = _check(stack, sig, rows, query)
        label = rows[0]["label"]
        filtered = _check(
            stack,
            sig,
            rows,
            query,
            filters=SearchFilters(label=label),
            keep=lambda r: r["label"] == label,
        )
    finally:
        search_keys.measure_recall(url, sig, "joint")
    assert plain >= 150 + 20  # the first round of the fitted stream, and the 20 unkeyed rows
    assert filtered < 150


def test_mixed_versions_during_a_rebuild(stack: Stack, fitted: dict[str, Any]) -> None:
    """Rows inserted after the fit (version 0) and a second version half written: still
    the numpy reference's answers; completing the rebuild retires version 1."""
    url, sig = stack.settings.database_url, fitted["sig"]
    late = _insert(stack, sig, _vectors(np.random.default_rng(8), 60, 20), "late")
    rows = fitted["rows"] + late
    with session_scope(url) as session:
        projection = search_keys.fit_projection(session, sig, "joint")
        assert projection is not None and projection.version == 2
        space = [s for s in key_spaces(session, sig, "joint") if s.version == 2][0]
        half = session.execute(
            select(Feature.id, Feature.vector)
            .where(Feature.signature == sig, Feature.order >= projection.prefix_order)
            .order_by(Feature.id)
            .limit(300)
        ).all()
        search_keys._write_keys(session, space, half)
        pid = projection.id
    with session_scope(url) as session:
        versions = set(
            session.scalars(select(Feature.key_version).where(Feature.signature == sig).distinct())
        )
    assert versions == {0, 1, 2}
    for i in (5, 400, 650):
        _check(stack, sig, rows, rows[i]["vector"] + 0.003)
    search_keys.rekey(url, pid)
    with session_scope(url) as session:
        states = dict(
            session.execute(
                select(SearchProjection.version, SearchProjection.state).where(
                    SearchProjection.signature == sig
                )
            ).all()
        )
        assert [s.version for s in key_spaces(session, sig, "joint")] == [0, 2]
    assert states == {1: "retired", 2: "active"}
    _check(stack, sig, rows, rows[650]["vector"] + 0.003)
    if url.startswith("postgresql"):  # version 2 in its partition, version 1's dropped
        name, table, features = _key_table(url, sig)
        assert name == f"search_keys_p{pid}" and table == features and len(table) == 640
        with session_scope(url) as session:
            ids = session.scalars(
                select(SearchProjection.id).where(SearchProjection.signature == sig)
            ).all()
            partitions = set(
                session.scalars(
                    text("SELECT relname FROM pg_class WHERE relname = ANY(:names)"),
                    {"names": [f"search_keys_p{i}" for i in ids]},
                )
            )
        assert partitions == {name}


def test_a_changed_vector_leaves_the_key_table(stack: Stack, fitted: dict[str, Any]) -> None:
    """A stored vector that changes gets version 0 from the trigger: its stale copy in the
    partition is not ranked, the row is found by its new vector; the next refresh gives it
    the active key again and replaces the copy."""
    url, sig = stack.settings.database_url, fitted["sig"]
    moved, target = fitted["rows"][100], fitted["rows"][300]
    query = target["vector"] + 0.0012

    def set_vector(vector: np.ndarray) -> list[dict[str, Any]]:
        with session_scope(url) as session:
            session.execute(
                update(Feature)
                .where(Feature.id == moved["id"])
                .values(vector=[float(v) for v in vector])
            )
            stored = session.execute(
                select(Feature.id, Feature.job_id, Feature.vector).where(Feature.signature == sig)
            ).all()
        return [{"id": i, "job_id": j, "vector": np.asarray(v)} for i, j, v in stored]

    current = set_vector(target["vector"] + 0.001)
    try:
        _check(stack, sig, current, query)
        if not url.startswith("postgresql"):
            return
        with session_scope(url) as session:
            version = session.scalar(select(Feature.key_version).where(Feature.id == moved["id"]))
        assert version == 0
        report = search_keys.refresh(url, sig, "joint")
        assert report["action"] == "top-up" and report["keyed"] == 1
        _, table, features = _key_table(url, sig)
        assert table == features  # the copy replaced by the new key
        _check(stack, sig, current, query)
    finally:
        set_vector(moved["vector"])
        if url.startswith("postgresql"):
            search_keys.refresh(url, sig, "joint")


@pytest.mark.slow
def test_refit_rules(stack: Stack) -> None:
    url, sig = stack.settings.database_url, space_signature("jacobi", 9, 2)
    _insert(stack, sig, _vectors(np.random.default_rng(1), 40, 20), "few")
    assert search_keys.refresh(url, sig, "joint")["action"] == "none"  # < MIN_ROWS
    first = search_keys.refresh(url, sig, "joint", force=True)
    assert first["action"] == "fit" and first["version"] == 1
    _insert(stack, sig, _vectors(np.random.default_rng(1), 10, 20), "more")
    again = search_keys.refresh(url, sig, "joint")
    assert again["action"] == "top-up" and again["keyed"] == 10
    _insert(stack, sig, _vectors(np.random.default_rng(1), 40, 20), "double")
    grown = search_keys.refresh(url, sig, "joint")
    assert grown["action"] == "fit" and grown["version"] == 2
    assert grown["reason"] == "rows grew from 40 to 90"


@pytest.mark.slow
def test_approximate_reports_its_recall(stack: Stack, fitted: dict[str, Any]) -> None:
    rows, sig = fitted["rows"], fitted["sig"]
    measured = search_keys.measure_recall(stack.settings.database_url, sig, "joint")
    body = {
        "vector": (rows[11]["vector"] + 0.003).tolist(),
        "signature": sig,
        "k": 10,
        "method": "approximate",
    }
    answer = stack.client.post("/v1/search", json=body).json()
    if stack.settings.database_url.startswith("postgresql"):
        assert answer["method"] == "approximate"
        recall = answer["recall"]
        assert recall == measured and fitted["report"]["recall"]["k"] == 10
        assert recall["k"] == 10 and recall["queries"] == search_keys.RECALL_QUERIES
        assert 0.0 < recall["recall"] <= 1.0
        assert "recall@10" in answer["notes"][0]
        assert answer["rows_read"] <= 2 * APPROX_ROWS + 20  # two keys in use, 20 unkeyed
    else:
        assert answer["method"] == "exact" and answer["recall"] is None and measured is None
        want = _reference(rows, np.asarray(body["vector"]), 10)
        assert [item["job_id"] for item in answer["items"]] == [w[0] for w in want]


def _decaying(rng: np.random.Generator, rows: int) -> np.ndarray:
    """Movement-like vectors of 2 coordinates at order 20: a 4-dimensional family whose
    coefficients decay fast (most variance in the orders up to 2), plus small noise."""
    scale = (1.0 + np.arange(21)) ** -2.0
    mixing = np.random.default_rng(5).normal(size=(4, 2, 21)) * scale
    latent = rng.normal(size=(rows, 4))
    full = np.einsum("rl,lck->rck", latent, mixing) + 1e-4 * rng.normal(size=(rows, 2, 21))
    return full.reshape(rows, -1)


@pytest.mark.slow
def test_low_order_queries_use_the_nested_key(stack: Stack) -> None:
    """The fitted key's first components read only the coefficients up to KEY_LOW_ORDER, so
    queries of orders 2 to 9 (below the key's prefix order) use the index on those
    components (a box query) and answer as the numpy reference; order 1 has none of them."""
    url, sig = stack.settings.database_url, space_signature("jacobi", 10, 2)
    rows = _insert(stack, sig, _decaying(np.random.default_rng(2), 300), "nest")
    report = search_keys.refresh(url, sig, "joint", force=True)
    assert report["action"] == "fit"
    with session_scope(url) as session:
        projection = session.scalars(
            select(SearchProjection).where(SearchProjection.signature == sig)
        ).one()
        orders = projection.component_orders
        components = np.asarray(projection.components)
    low = search_keys.KEY_LOW_ORDER
    assert projection.prefix_order > low and orders is not None
    assert orders[: search_keys.LOW_COMPONENTS] == [low] * search_keys.LOW_COMPONENTS
    assert orders[-1] == projection.prefix_order and len(orders) == len(components) <= KEY_SIZE
    np.testing.assert_allclose(components @ components.T, np.eye(len(orders)), atol=1e-12)
    for c, order in zip(components, orders, strict=True):  # no weight past its order
        assert not np.any(c.reshape(2, -1)[:, order + 1 :])
    postgres = url.startswith("postgresql")
    rng = np.random.default_rng(4)
    for order in (1, 2, 5):
        query = rows[17]["vector"].reshape(2, 21)[:, : order + 1].ravel()
        query = query + 1e-3 * rng.normal(size=query.size)
        want = _reference(rows, query, 10)
        with session_scope(url) as session:
            out = nearest(session, sig, "joint", query.tolist(), 10)
        assert out.method == ("index" if postgres and order >= low else "exact"), out.notes
        assert [h.job_id for h in out.hits] == [w[0] for w in want]
        np.testing.assert_allclose([h.distance for h in out.hits], [w[1] for w in want])
        if out.method == "index":
            assert out.rows_read < len(rows) / 3


def test_inserts_carry_the_active_key(stack: Stack, fitted: dict[str, Any]) -> None:
    """store_features writes the active fitted key with each row it can carry (version 1
    here: no top-up needed), version 0 for the shorter ones; answers stay the reference's."""
    url, sig = stack.settings.database_url, fitted["sig"]
    template = fitted["rows"][0]
    with session_scope(url) as session:
        job = session.get(Feature, template["id"])
        assert job is not None
        result_id, job_id = job.result_id, job.job_id
        vectors = _vectors(np.random.default_rng(30), 20, 20).tolist()
        vectors += _vectors(np.random.default_rng(31), 5, 2).tolist()
        written = search_keys.store_features(
            session,
            [
                {
                    "result_id": result_id,
                    "job_id": job_id,
                    "kind": "joint",
                    "signature": sig,
                    "order": len(v) // 2 - 1,
                    "vector": v,
                    "boundary": None,
                    "endpoints": [0.1, 0.2, 0.3, 0.4],
                    "label": "stored",
                    "model": "planar2",
                    "cost_type": "msd",
                }
                for v in vectors
            ],
        )
        assert written == 25
        versions = dict(
            session.execute(
                select(Feature.order, func.max(Feature.key_version))
                .where(Feature.signature == sig, Feature.label == "stored")
                .group_by(Feature.order)
            ).all()
        )
        active = max(s.version for s in key_spaces(session, sig, "joint"))
    postgres = url.startswith("postgresql")
    assert versions == ({20: active, 2: 0} if postgres else {20: 0, 2: 0})
    if postgres:  # the 20 rows with the active key are in its partition at once
        _, table, features = _key_table(url, sig)
        assert table == features
    new = [
        {"id": None, "job_id": job_id, "vector": np.asarray(v), "label": "stored"} for v in vectors
    ]
    with session_scope(url) as session:
        ids = session.scalars(
            select(Feature.id)
            .where(Feature.signature == sig, Feature.label == "stored")
            .order_by(Feature.id)
        ).all()
    for row, i in zip(new, ids, strict=True):
        row["id"] = i
    rows = [r for r in fitted["rows"]] + new
    _check(
        stack,
        sig,
        rows,
        np.asarray(vectors[3]) + 0.002,
        10,
        SearchFilters(label="stored"),
        lambda r: r["label"] == "stored",
    )


def test_refresh_runs_one_rebuild_at_a_time(stack: Stack, monkeypatch: pytest.MonkeyPatch) -> None:
    """The workers' refresh (KeyRefresher, in a thread) skips while another connection
    holds the lock, then fits what is due; on SQLite (no keys) it does nothing."""
    from service.core.db import get_engine
    from service.worker.tasks import KeyRefresher, refresh_keys

    url, sig = stack.settings.database_url, space_signature("jacobi", 11, 2)
    _insert(stack, sig, _vectors(np.random.default_rng(7), 40, 20), "lock")
    if not url.startswith("postgresql"):
        assert search_keys.refresh_locked(url) == [] and refresh_keys(url) == []
        return
    # this signature only (the others belong to other tests), due at 40 rows
    monkeypatch.setattr(search_keys, "MIN_ROWS", 40)
    monkeypatch.setattr(
        search_keys, "refresh_all", lambda u, force=False: [search_keys.refresh(u, sig, "joint")]
    )
    lock = func.hashtext(search_keys.REFRESH_LOCK)
    with get_engine(url).connect() as holder:
        holder.execute(select(func.pg_advisory_lock(lock)))
        assert search_keys.refresh_locked(url) is None  # another rebuild runs
        holder.execute(select(func.pg_advisory_unlock(lock)))
        holder.commit()
    refresher = KeyRefresher.__new__(KeyRefresher)
    refresher.thread = None
    thread = refresher.tick(stack.settings)
    assert thread is not None
    thread.join(120)
    with session_scope(url) as session:
        states = session.scalars(
            select(SearchProjection.state).where(SearchProjection.signature == sig)
        ).all()
    assert states == ["active"]
    again = refresh_keys(url)  # nothing drifted, no row left on version 0: nothing to do
    assert again is not None and [r["action"] for r in again] == ["none"]
    assert again[0]["reason"] == "every row that can carry the active key has it"
