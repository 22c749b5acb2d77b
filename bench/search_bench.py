"""Nearest-movement search on PostgreSQL: cube GiST KNN versus the exact numpy scan.

Creates a scratch database ``armopt_bench_<random>`` on the server of ``--database-url``
(default ``ARMOPT_TEST_DATABASE_URL`` or postgresql+psycopg://postgres@127.0.0.1:5432/postgres),
migrates it, stores ``--rows`` feature vectors of 22 dimensions (the signature of a planar
two-joint movement at order 10: ``jacobi/m3/N10/n2/v1``) spread over ``--jobs`` succeeded
jobs, and measures

- the insert rate of feature rows (batched INSERTs through the ORM's table, including the
  trigger that fills the cube column),
- the latency of ``service.search.nearest`` with k = 10, indexed (KNN stream on the cube key
  with exact pruning) and exact (numpy scan), p50 and p95, and that both give the same answer,
- the plan of the indexed query (it must be an index scan of ``ix_features_knn``).

The database is dropped at the end unless ``--keep``.

    .venv/bin/python bench/search_bench.py                   # 100 000 rows, ~1 min
    .venv/bin/python bench/search_bench.py --rows 20000 --queries 50
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import uuid
from pathlib import Path

import numpy as np
from sqlalchemy import create_engine, insert, text
from sqlalchemy.engine import make_url

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service import search  # noqa: E402
from service.db import get_engine, migrate, session_scope  # noqa: E402
from service.features import signature  # noqa: E402
from service.models import Feature, Job, Result, utcnow  # noqa: E402

SIG = signature("jacobi", 3, 2)
DIM = 22


def _admin(url: str, sql: str) -> None:
    engine = create_engine(url, isolation_level="AUTOCOMMIT")
    with engine.connect() as connection:
        connection.execute(text(sql))
    engine.dispose()


def _percentiles(seconds: list[float]) -> tuple[float, float]:
    ms = np.asarray(seconds) * 1e3
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 95))


def _vectors(rng: np.random.Generator, rows: int) -> np.ndarray:
    """Coefficient-like vectors: a few clusters, coefficients decaying with k."""
    scale = np.tile(0.5 / (1.0 + np.arange(11)) ** 1.5, 2)
    centres = rng.normal(size=(50, DIM)) * scale
    return centres[rng.integers(0, 50, rows)] + 0.3 * rng.normal(size=(rows, DIM)) * scale


def _populate(url: str, rows: int, jobs: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    now = utcnow()
    engine = get_engine(url)
    job_ids = [str(uuid.uuid4()) for _ in range(jobs)]
    with engine.begin() as connection:
        connection.execute(insert(Result), [
            {"id": jid, "spec_hash": uuid.uuid4().hex, "solver_version": "bench", "success": True,
             "status": "converged", "message": "", "cost": float(i), "emax": 0.0,
             "residuals": {}, "timings": {}, "document": {}, "created_at": now}
            for i, jid in enumerate(job_ids)
        ])
        connection.execute(insert(Job), [
            {"id": jid, "spec": {}, "spec_hash": uuid.uuid4().hex, "solver_version": "bench",
             "label": f"bench-{i % 10}", "model": "planar2", "cost": "msd", "fresh": False,
             "idempotency_key": None, "request_hash": "x", "state": "succeeded", "attempts": 1,
             "cancel_requested": False, "result_id": jid, "result_reused": False,
             "created_at": now}
            for i, jid in enumerate(job_ids)
        ])
    vectors = _vectors(rng, rows)
    ends = rng.uniform(-1, 2, size=(rows, 4)).round(2)
    batch = 5000
    start = time.perf_counter()
    for first in range(0, rows, batch):
        chunk = range(first, min(rows, first + batch))
        with engine.begin() as connection:
            connection.execute(insert(Feature), [
                {"result_id": job_ids[i % jobs], "job_id": job_ids[i % jobs], "kind": "joint",
                 "signature": SIG, "order": 10, "vector": vectors[i].tolist(),
                 "boundary": {"type": "discrete", "start": [ends[i, :2].tolist()],
                              "end": [ends[i, 2:].tolist()]},
                 "endpoints": ends[i].tolist()}
                for i in chunk
            ])
    seconds = time.perf_counter() - start
    with engine.connect() as connection:
        connection.execution_options(isolation_level="AUTOCOMMIT").execute(
            text("VACUUM ANALYZE features"))
    return vectors, rows / seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--database-url", default=os.environ.get(
        "ARMOPT_TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"))
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--jobs", type=int, default=1000)
    parser.add_argument("--queries", type=int, default=200, help="indexed searches timed")
    parser.add_argument("--exact-queries", type=int, default=20, help="exact scans timed")
    parser.add_argument("--keep", action="store_true", help="keep the scratch database")
    args = parser.parse_args()

    name = f"armopt_bench_{uuid.uuid4().hex[:8]}"
    _admin(args.database_url, f'CREATE DATABASE "{name}"')
    url = make_url(args.database_url).set(database=name).render_as_string(hide_password=False)
    rng = np.random.default_rng(2006)
    try:
        migrate(url)
        vectors, rate = _populate(url, args.rows, args.jobs, rng)
        print(f"stored {args.rows} feature vectors of {DIM} dimensions "
              f"({args.jobs} jobs): insert rate {rate:,.0f} rows/s")

        queries = vectors[rng.integers(0, args.rows, args.queries)] + 0.01 * rng.normal(
            size=(args.queries, DIM))
        with session_scope(url) as session:  # warm-up: caches, plan
            search.nearest(session, SIG, "joint", queries[0].tolist(), 10, method="index")
            plan = session.execute(text(
                "EXPLAIN SELECT features.id FROM features JOIN jobs ON jobs.id = features.job_id "
                "JOIN results ON results.id = features.result_id WHERE features.signature = :s "
                "AND features.kind = 'joint' AND results.success AND features.knn_key IS NOT "
                "NULL ORDER BY features.knn_key <-> cube(CAST(:q AS float8[])) LIMIT 64"
            ), {"s": SIG, "q": queries[0][search.key_index(2, 11)].tolist()}).scalars().all()
        uses_index = any("ix_features_knn" in line for line in plan)
        timed: dict[str, list[float]] = {"index": [], "exact": []}
        answers: dict[str, list[list[str]]] = {"index": [], "exact": []}
        for method, count in (("index", args.queries), ("exact", args.exact_queries)):
            for query in queries[:count]:
                start = time.perf_counter()
                with session_scope(url) as session:
                    out = search.nearest(session, SIG, "joint", query.tolist(), 10, method=method)
                timed[method].append(time.perf_counter() - start)
                answers[method].append([hit.job_id + str(hit.feature_id) for hit in out.hits])
                assert out.method == method
        same = answers["index"][: args.exact_queries] == answers["exact"]

        filtered = []
        for query in queries[:50]:
            start = time.perf_counter()
            with session_scope(url) as session:
                search.nearest(session, SIG, "joint", query.tolist(), 10, search.SearchFilters(
                    label="bench-3", start=[0.5, 0.5], tolerance=0.8), method="index")
            filtered.append(time.perf_counter() - start)

        p50, p95 = _percentiles(timed["index"])
        e50, e95 = _percentiles(timed["exact"])
        f50, f95 = _percentiles(filtered)
        print(f"k = 10 search, indexed (cube GiST KNN): p50 {p50:.1f} ms, p95 {p95:.1f} ms "
              f"({args.queries} queries) {'PASS' if p95 < 50 else 'FAIL'} (target p95 < 50 ms)")
        print(f"k = 10 search, exact scan (numpy):     p50 {e50:.1f} ms, p95 {e95:.1f} ms "
              f"({args.exact_queries} queries); speed-up x{e50 / p50:.0f} at p50")
        print(f"k = 10 search, indexed + label and start-point filters: p50 {f50:.1f} ms, "
              f"p95 {f95:.1f} ms (50 queries)")
        print(f"indexed and exact answers identical: {same}; plan uses ix_features_knn: "
              f"{uses_index}")
        if not uses_index:
            print("\n".join(plan))
        return 0 if same and uses_index else 1
    finally:
        get_engine(url).dispose()
        if not args.keep:
            _admin(args.database_url, f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        else:
            print(f"kept database {name}")


if __name__ == "__main__":
    sys.exit(main())
