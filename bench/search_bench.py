"""Nearest-movement search on PostgreSQL at 1e4 to 1e6 stored vectors.

Creates a scratch database ``armopt_bench_<random>`` on the server of ``--database-url``
(default ``ARMOPT_TEST_DATABASE_URL`` or postgresql+psycopg://postgres@127.0.0.1:5432/postgres),
migrates it and grows it through the sizes of ``--rows`` (default 10000,100000). The stored
vectors are realistic: ``--movements`` planar two-joint movements are solved first (a sweep
over start and end targets, durations 0.8 and 1.2 s and the costs msd m=3, mctc horizontal,
mctc vertical; all in the signature ``jacobi/m3/n2/v1``, features at order 20: 42
components; cached in ``--cache``), and every stored row is one of them mixed with a random
other of the same cost (weight up to 0.3: a movement between nearby targets), scaled by
1 +- 5 % and perturbed by 5 % of the spread of each coefficient, with its end points mixed
alike, one of 20 labels (subjects) and the cost's type.

At each size it

- inserts the new rows (``service.domain.search_keys.store_features``: keys computed in numpy,
  one COPY per 10 000 rows, through the GiST index) and reports the insert rate, with the
  rate of the former path (an executemany INSERT whose trigger computes the key, rolled
  back) at the same size as its peer,
- refreshes the fitted key (``service.domain.search_keys.refresh``: a fit when the rows have
  grown 2x, then the rebuild of the keys; reported with its time),
- times ``service.domain.search.nearest`` with k = 10: plain (order-20 and order-10 queries, half
  each: perturbed stored movements), filtered (the query's label and start point within
  0.15 rad) and ``method: approximate``; p50, p95, and the rows read per query,
- checks that indexed and exact-scan answers are identical on ``--exact-queries`` queries,
  and reports the recall of the approximate answers against the indexed ones,
- reports the load average of the machine (the timings are only comparable at equal load).

The growth exponent of p95 between consecutive sizes is ``log(p95_b / p95_a) /
log(n_b / n_a)`` (1 = linear in the store). ``--plot docs/search-latency.png`` draws p50/p95
against the store size (matplotlib, the ``bench`` extra); ``--json`` writes the figures.
The database is dropped at the end unless ``--keep``.

``--compare A,B`` measures two kept databases (e.g. a 1e5 and a 1e6 store) interleaved, in
blocks of 10 queries alternating between them, so that both see the same load: the ratio of
their p95 is the growth figure of the issue (queries: stored vectors of each database
perturbed as above).

    .venv/bin/python bench/search_bench.py                          # 1e4, 1e5: ~5 min
    .venv/bin/python bench/search_bench.py --rows 10000,100000,1000000 --jobs 10000 \\
        --plot docs/search-latency.png --json docs/search-latency.json
    .venv/bin/python bench/search_bench.py --compare armopt_bench_1e5,armopt_bench_1e6
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np
from sqlalchemy import create_engine, func, insert, select, text
from sqlalchemy.engine import make_url
from sqlalchemy.orm import Session

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from service.core.db import get_engine, migrate, session_scope  # noqa: E402
from service.core.tables import Feature, Job, Result, utcnow  # noqa: E402
from service.domain import search, search_keys  # noqa: E402
from service.domain.features import extract_features, space_signature  # noqa: E402
from service.domain.search_keys import refresh, store_features  # noqa: E402

SIG = space_signature("jacobi", 3, 2)
LABELS = 20
#: Hand targets (m) of the sweep, in the planar arm's workspace (shoulder at the origin).
TARGETS = [(0.0, 0.3), (0.0, 0.5), (-0.2, 0.4), (0.2, 0.4), (-0.1, 0.55), (0.15, 0.3)]
COSTS = [
    {"type": "msd", "m": 3},
    {"type": "mctc", "plane": "horizontal"},
    {"type": "mctc", "plane": "vertical"},
]
DURATIONS = [0.8, 1.2]


def _admin(url: str, sql: str) -> None:
    engine = create_engine(url, isolation_level="AUTOCOMMIT")
    with engine.connect() as connection:
        connection.execute(text(sql))
    engine.dispose()


def _percentiles(seconds: list[float]) -> tuple[float, float]:
    ms = np.asarray(seconds) * 1e3
    return float(np.percentile(ms, 50)), float(np.percentile(ms, 95))


def _movements(count: int, cache: Path) -> dict[str, np.ndarray]:
    """Solved movements of the sweep: vectors (order 20), end points, cost index."""
    if cache.exists():
        data = dict(np.load(cache))
        if len(data["vectors"]) >= count:
            return {key: value[:count] for key, value in data.items()}
    from solver.pipeline import solve_spec

    grid = [
        (c, d, a, b)
        for c in range(len(COSTS))
        for d in DURATIONS
        for a in range(len(TARGETS))
        for b in range(len(TARGETS))
        if a != b
    ]
    rng = np.random.default_rng(14)
    vectors, ends, costs = [], [], []
    started = time.perf_counter()
    for c, duration, a, b in [grid[i] for i in rng.permutation(len(grid))]:
        if len(vectors) == count:
            break
        spec = {
            "model": {"type": "planar2"},
            "cost": COSTS[c],
            "duration": duration,
            "boundary": {
                "type": "discrete",
                "start": {"hand": list(TARGETS[a])},
                "end": {"hand": list(TARGETS[b])},
            },
            "solver": {"order_max": 10, "intervals": 40},
        }
        document = solve_spec(spec)
        rows = [row for row in extract_features(document, "r", "j") if row.kind == "joint"]
        if not rows:
            continue
        vectors.append(rows[0].vector)
        ends.append(rows[0].endpoints)
        costs.append(c)
    print(
        f"solved {len(vectors)} movements in {time.perf_counter() - started:.0f} s "
        f"(cached in {cache})",
        flush=True,
    )
    data = {"vectors": np.asarray(vectors), "ends": np.asarray(ends), "costs": np.asarray(costs)}
    np.savez(cache, **data)
    return data


def _rows(
    base: dict[str, np.ndarray], count: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Perturbed mixtures of the solved movements: vectors, end points, cost index."""
    vectors, ends, costs = base["vectors"], base["ends"], base["costs"]
    spread = vectors.std(axis=0)
    first = rng.integers(0, len(vectors), count)
    partner = np.empty(count, dtype=int)
    for c in np.unique(costs):
        same = np.flatnonzero(costs == c)
        mine = costs[first] == c
        partner[mine] = rng.choice(same, int(mine.sum()))
    w = rng.uniform(0, 0.3, count)[:, None]
    scale = 1.0 + 0.05 * rng.normal(size=(count, 1))
    out = scale * ((1 - w) * vectors[first] + w * vectors[partner])
    out += 0.05 * spread * rng.normal(size=out.shape)
    points = ((1 - w) * ends[first] + w * ends[partner]).round(3)
    return out, points, costs[first]


def _label(i: int) -> str:
    return f"subject-{i % LABELS}"


def _row(
    index: int, vector: np.ndarray, endpoints: np.ndarray, job_ids: list[str], cost_type: str
) -> dict[str, Any]:
    """The ``store_features`` row of stored vector number ``index``."""
    job_id = job_ids[index % len(job_ids)]
    return {
        "result_id": job_id,
        "job_id": job_id,
        "kind": "joint",
        "signature": SIG,
        "order": 20,
        "vector": vector.tolist(),
        "boundary": None,
        "endpoints": endpoints.tolist(),
        "label": _label(index),
        "model": "planar2",
        "cost_type": cost_type,
    }


def _populate(
    url: str,
    first: int,
    vectors: np.ndarray,
    points: np.ndarray,
    costs: np.ndarray,
    job_ids: list[str],
) -> float:
    """Insert the arrays as rows ``first ..`` by ``service.domain.search_keys.store_features``
    (keys computed in numpy, COPY), in transactions of 10 000; returns rows per second."""
    batch = 10_000
    started = time.perf_counter()
    for lo in range(0, len(vectors), batch):
        chunk = range(lo, min(len(vectors), lo + batch))
        with session_scope(url) as session:
            store_features(
                session,
                [
                    _row(first + i, vectors[i], points[i], job_ids, COSTS[costs[i]]["type"])
                    for i in chunk
                ],
            )
    return len(vectors) / (time.perf_counter() - started)


def _probe_rates(
    url: str, vectors: np.ndarray, points: np.ndarray, job_ids: list[str]
) -> tuple[float, float]:
    """Rows per second of ``store_features`` and of the former insert path (one executemany
    ``INSERT`` whose trigger computes the key and the end-point cube) into the store at its
    current size, the same rows each, in transactions that are rolled back (the store does
    not change)."""
    rows = [_row(i, vectors[i], points[i], job_ids, "msd") for i in range(len(vectors))]
    started = time.perf_counter()
    with get_engine(url).connect() as connection:
        session = Session(bind=connection)
        store_features(session, rows)
        rate = len(rows) / (time.perf_counter() - started)
        session.rollback()
        session.close()
    former = [{**r, "expansion_order": r["order"]} for r in rows]
    for r in former:
        del r["order"]
    started = time.perf_counter()
    with get_engine(url).connect() as connection:
        transaction = connection.begin()
        connection.execute(insert(Feature), former)
        peer = len(rows) / (time.perf_counter() - started)
        transaction.rollback()
    return rate, peer


def _jobs(url: str, jobs: int) -> list[str]:
    now = utcnow()
    job_ids = [str(uuid.uuid4()) for _ in range(jobs)]
    with get_engine(url).begin() as connection:
        connection.execute(
            insert(Result),
            [
                {
                    "id": jid,
                    "spec_hash": uuid.uuid4().hex,
                    "solver_version": "bench",
                    "success": True,
                    "status": "converged",
                    "message": "",
                    "cost": float(i),
                    "emax": 0.0,
                    "residuals": {},
                    "timings": {},
                    "document": {},
                    "created_at": now,
                }
                for i, jid in enumerate(job_ids)
            ],
        )
        connection.execute(
            insert(Job),
            [
                {
                    "id": jid,
                    "spec": {},
                    "spec_hash": uuid.uuid4().hex,
                    "solver_version": "bench",
                    "label": "bench",
                    "model": "planar2",
                    "cost": "msd",
                    "fresh": False,
                    "idempotency_key": None,
                    "request_hash": "x",
                    "state": "succeeded",
                    "attempts": 1,
                    "cancel_requested": False,
                    "result_id": jid,
                    "result_reused": False,
                    "created_at": now,
                }
                for jid in job_ids
            ],
        )
    return job_ids


def _stored(server_url: str, name: str) -> int | None:
    """Rows of the bench's signature in database ``name``, or ``None`` if it does not exist."""
    engine = create_engine(server_url)
    with engine.connect() as connection:
        exists = connection.execute(
            text("SELECT 1 FROM pg_database WHERE datname = :name"), {"name": name}
        ).first()
    engine.dispose()
    if exists is None:
        return None
    url = make_url(server_url).set(database=name).render_as_string(hide_password=False)
    with get_engine(url).connect() as connection:
        return int(
            connection.execute(
                select(func.count()).select_from(Feature).where(Feature.signature == SIG)
            ).scalar_one()
        )


def _job_ids(url: str) -> list[str]:
    """The bench's job ids of a reused database, in the order they were made."""
    with get_engine(url).connect() as connection:
        return list(connection.execute(select(Result.id).order_by(Result.cost)).scalars())


def _vacuum(url: str) -> None:
    with get_engine(url).connect() as connection:
        connection.execution_options(isolation_level="AUTOCOMMIT").execute(
            text("VACUUM ANALYZE features")
        )


def _timed(
    url: str, queries: list[tuple[list[float], search.SearchFilters]], method: search.Method
) -> tuple[list[float], list[int], list[list[int]]]:
    seconds, read, answers = [], [], []
    for vector, filters in queries:
        started = time.perf_counter()
        with session_scope(url) as session:
            out = search.nearest(session, SIG, "joint", vector, 10, filters, method)
        seconds.append(time.perf_counter() - started)
        read.append(out.rows_read)
        answers.append([hit.feature_id for hit in out.hits])
    return seconds, read, answers


def _measure(
    url: str,
    stored: np.ndarray,
    points: np.ndarray,
    labels: list[str],
    args: argparse.Namespace,
    rng: np.random.Generator,
) -> dict[str, Any]:
    """Latency, rows read, identity and recall at the current size."""
    picks = rng.integers(0, len(stored), args.queries)
    spread = stored.std(axis=0)
    plain, filtered = [], []
    for j, i in enumerate(picks):
        vector = stored[i] + 0.02 * spread * rng.normal(size=stored.shape[1])
        if j % 2:  # a measurement projected at order 10
            vector = vector.reshape(2, 21)[:, :11].ravel()
        plain.append((vector.tolist(), search.SearchFilters()))
        filtered.append(
            (
                vector.tolist(),
                search.SearchFilters(label=labels[i], start=points[i][:2].tolist(), tolerance=0.15),
            )
        )
    _timed(url, plain[:5], "index")  # warm-up: caches, plans
    out: dict[str, Any] = {"load": os.getloadavg()}
    answers: dict[str, list[list[int]]] = {}
    for name, queries, method in (
        ("plain", plain, "index"),
        ("filtered", filtered, "index"),
        ("approximate", plain, "approximate"),
    ):
        seconds, read, answers[name] = _timed(url, queries, method)
        p50, p95 = _percentiles(seconds)
        out[name] = {
            "p50": p50,
            "p95": p95,
            "rows_read_mean": float(np.mean(read)),
            "rows_read_p95": float(np.percentile(read, 95)),
        }
    hits = sum(
        len(set(a) & set(b)) for a, b in zip(answers["approximate"], answers["plain"], strict=True)
    )
    out["approximate"]["recall"] = hits / max(1, sum(len(b) for b in answers["plain"]))
    exact_seconds, _, exact = _timed(url, plain[: args.exact_queries], "exact")
    exact_f = _timed(url, filtered[: args.exact_queries], "exact")[2]
    out["exact"] = {"p50": _percentiles(exact_seconds)[0], "queries": args.exact_queries}
    out["identical"] = (
        exact == answers["plain"][: args.exact_queries]
        and exact_f == answers["filtered"][: args.exact_queries]
    )
    return out


def _stored_queries(
    url: str, count: int, rng: np.random.Generator
) -> list[tuple[list[float], search.SearchFilters, search.SearchFilters]]:
    """Plain and filtered queries from ``count`` random stored rows of a kept database,
    perturbed as in :func:`_measure` (the spread from 5000 stored vectors)."""
    with session_scope(url) as session:
        top = session.execute(select(func.max(Feature.id))).scalar_one()
        picked = session.execute(
            select(Feature.vector, Feature.endpoints, Feature.label).where(
                Feature.id.in_(rng.integers(1, top + 1, 2 * count).tolist())
            )
        ).all()[:count]
        sample = search_keys._sample(session, SIG, "joint", 5000)
        spread = np.asarray(sample, dtype=float).std(axis=0)
    out = []
    for j, row in enumerate(picked):
        vector = np.asarray(row.vector) + 0.02 * spread * rng.normal(size=spread.size)
        if j % 2:
            vector = vector.reshape(2, 21)[:, :11].ravel()
        filters = search.SearchFilters(label=row.label, start=row.endpoints[:2], tolerance=0.15)
        out.append((vector.tolist(), search.SearchFilters(), filters))
    return out


def _compare(server_url: str, names: list[str], count: int) -> None:
    """p50/p95 of plain and filtered queries on kept databases, interleaved in blocks of 10
    queries, and the ratio of each p95 to the first database's."""
    rng = np.random.default_rng(2006)
    urls = [
        make_url(server_url).set(database=n).render_as_string(hide_password=False) for n in names
    ]
    queries = [_stored_queries(url, count, rng) for url in urls]
    for url, qs in zip(urls, queries, strict=True):
        _timed(url, [(q[0], q[1]) for q in qs[:5]], "index")  # warm-up
    print(f"  load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    for which, name in ((1, "plain"), (2, "filtered")):
        seconds: list[list[float]] = [[] for _ in urls]
        read: list[list[int]] = [[] for _ in urls]
        for start in range(0, count, 10):
            for i, (url, qs) in enumerate(zip(urls, queries, strict=True)):
                got = _timed(url, [(q[0], q[which]) for q in qs[start : start + 10]], "index")
                seconds[i] += got[0]
                read[i] += got[1]
        p95_first = _percentiles(seconds[0])[1]
        for i, db in enumerate(names):
            p50, p95 = _percentiles(seconds[i])
            print(
                f"  {name:9} {db:24} p50 {p50:6.1f} ms  p95 {p95:6.1f} ms (x{p95 / p95_first:.2f})"
                f"  rows read mean {np.mean(read[i]):5.0f}  p95 {np.percentile(read[i], 95):5.0f}"
            )
    print(f"  load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}", flush=True)


def _plot(path: Path, figures: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sizes = [f["rows"] for f in figures]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, style in (("plain", "o-"), ("filtered", "s-"), ("approximate", "^--")):
        ax.plot(sizes, [f[name]["p95"] for f in figures], style, label=f"{name} p95")
        ax.plot(sizes, [f[name]["p50"] for f in figures], style, alpha=0.4, label=f"{name} p50")
    ax.axhline(50, color="grey", lw=0.8, ls=":")
    ax.axhline(100, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("stored vectors (jacobi/m3/n2/v1, order 20)")
    ax.set_ylabel("latency of a k = 10 search, ms")
    load = ", ".join(f"{f['load'][0]:.1f}" for f in figures)
    ax.set_title(f"armopt search, PostgreSQL, 2 cores (load {load})", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--database-url",
        default=os.environ.get(
            "ARMOPT_TEST_DATABASE_URL", "postgresql+psycopg://postgres@127.0.0.1:5432/postgres"
        ),
    )
    parser.add_argument(
        "--rows", default="10000,100000", help="store sizes, comma-separated, increasing"
    )
    parser.add_argument("--jobs", type=int, default=1000)
    parser.add_argument("--movements", type=int, default=120, help="solved base movements")
    parser.add_argument("--cache", type=Path, default=Path("/tmp/armopt_search_movements.npz"))
    parser.add_argument("--queries", type=int, default=200, help="timed searches per kind")
    parser.add_argument("--exact-queries", type=int, default=5, help="exact scans compared")
    parser.add_argument("--plot", type=Path, help="PNG of latency against store size")
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    parser.add_argument("--keep", action="store_true", help="keep the scratch database")
    parser.add_argument(
        "--peer-rows", type=int, default=10_000, help="rows of the insert probes (rolled back)"
    )
    parser.add_argument(
        "--database",
        help="reuse (or create and keep) this database: the rows it has are not inserted "
        "again (same --rows and seed: the same rows), so a 1e6 store is built once",
    )
    parser.add_argument(
        "--compare",
        help="kept databases, comma-separated: measure them interleaved (no inserts)",
    )
    args = parser.parse_args()
    if args.compare:
        _compare(args.database_url, args.compare.split(","), args.queries)
        return 0
    sizes = [int(float(s)) for s in args.rows.split(",")]

    base = _movements(args.movements, args.cache)
    name = args.database or f"armopt_bench_{uuid.uuid4().hex[:8]}"
    url = make_url(args.database_url).set(database=name).render_as_string(hide_password=False)
    stored = _stored(args.database_url, name) if args.database else None
    if stored is None:
        _admin(args.database_url, f'CREATE DATABASE "{name}"')
    keep = args.keep or args.database is not None
    rng = np.random.default_rng(2006)
    figures: list[dict[str, Any]] = []
    try:
        migrate(url)
        job_ids = _job_ids(url) if stored else _jobs(url, args.jobs)
        vectors, points, costs = _rows(base, sizes[-1], rng)
        labels = [_label(i) for i in range(sizes[-1])]
        done = stored or 0
        for size in sizes:
            if size <= done and figures:
                continue
            rate = math.nan
            if size > done:
                new = slice(done, size)
                rate = _populate(url, done, vectors[new], points[new], costs[new], job_ids)
                done = size
                _vacuum(url)
            probe, peer = _probe_rates(
                url, vectors[: args.peer_rows], points[: args.peer_rows], job_ids
            )
            size = done
            started = time.perf_counter()
            report = refresh(url, SIG, "joint")
            rebuild = time.perf_counter() - started
            _vacuum(url)
            print(
                f"{size:>8} rows: bulk insert {rate:,.0f} rows/s; into the store of this "
                f"size {probe:,.0f} rows/s, the former executemany INSERT through the "
                f"trigger {peer:,.0f} rows/s (x{probe / peer:.2f}); key {report['action']} "
                f"({report.get('reason')}), {report.get('keyed', 0)} rows keyed in "
                f"{rebuild:.0f} s",
                flush=True,
            )
            figure = _measure(url, vectors[:size], points[:size], labels[:size], args, rng)
            figure.update(
                rows=size,
                insert_rate=rate,
                probe_insert_rate=probe,
                peer_insert_rate=peer,
                key=report,
                rebuild_seconds=rebuild,
            )
            figures.append(figure)
            _print(figure, figures)
        if args.json:
            args.json.write_text(json.dumps(figures, indent=1, default=str))
        if args.plot:
            _plot(args.plot, figures)
            print(f"plot: {args.plot}")
        return 0 if all(f["identical"] for f in figures) else 1
    finally:
        get_engine(url).dispose()
        if not keep:
            _admin(args.database_url, f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        else:
            print(f"kept database {name}")


def _print(figure: dict[str, Any], figures: list[dict[str, Any]]) -> None:
    load = " ".join(f"{x:.2f}" for x in figure["load"])
    print(f"  load average {load}")
    for name in ("plain", "filtered", "approximate"):
        f = figure[name]
        extra = f", recall@10 {f['recall']:.3f}" if "recall" in f else ""
        print(
            f"  {name:12} p50 {f['p50']:7.1f} ms  p95 {f['p95']:7.1f} ms  rows read "
            f"mean {f['rows_read_mean']:7.0f}  p95 {f['rows_read_p95']:7.0f}{extra}"
        )
    print(
        f"  exact scan   p50 {figure['exact']['p50']:7.0f} ms ({figure['exact']['queries']} "
        f"queries); indexed and exact answers identical: {figure['identical']}"
    )
    if len(figures) > 1:
        a, b = figures[-2], figure
        ratio = math.log(b["rows"] / a["rows"])
        for name in ("plain", "filtered"):
            growth = b[name]["p95"] / a[name]["p95"]
            print(
                f"  growth {a['rows']} -> {b['rows']} ({name}): p95 x{growth:.2f}, "
                f"exponent {math.log(growth) / ratio:.2f}"
            )
    sys.stdout.flush()


if __name__ == "__main__":
    sys.exit(main())
