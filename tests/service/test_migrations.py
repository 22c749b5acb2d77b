"""The Alembic migrations: upgrade from empty, match the models, downgrade to empty."""

from __future__ import annotations

import json
from datetime import UTC, datetime

import sqlalchemy as sa
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect

from service.core.db import alembic_config, get_engine, migrate
from service.core.tables import Base, include_object
from tests.service.conftest import Backend

TABLES = {
    "jobs",
    "results",
    "features",
    "sweeps",
    "sweep_points",
    "movements",
    "movement_features",
    "search_projections",
}


def test_upgrade_from_empty_then_downgrade(scratch_backend: Backend) -> None:
    url = scratch_backend.database_url
    engine = get_engine(url)
    assert not TABLES & set(inspect(engine).get_table_names())

    migrate(url)
    assert TABLES <= set(inspect(engine).get_table_names())
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"include_object": include_object})
        assert context.get_current_revision() is not None
        assert compare_metadata(context, Base.metadata) == [], "models and migrations differ"

    command.downgrade(alembic_config(url), "base")
    assert not TABLES & set(inspect(engine).get_table_names())

    migrate(url)  # and back up again
    assert TABLES <= set(inspect(engine).get_table_names())


def _legacy_rows(url: str) -> None:
    """At revision 0002: two succeeded jobs with joint features of order 10 and 5 under the
    old signatures (with N), and a failed one."""
    now = datetime.now(UTC).replace(tzinfo=None)
    results = sa.table(
        "results",
        *(
            sa.column(c)
            for c in (
                "id",
                "spec_hash",
                "solver_version",
                "success",
                "status",
                "message",
                "residuals",
                "timings",
                "document",
                "created_at",
            )
        ),
    )
    jobs = sa.table(
        "jobs",
        *(
            sa.column(c)
            for c in (
                "id",
                "spec",
                "spec_hash",
                "solver_version",
                "label",
                "model",
                "cost",
                "fresh",
                "request_hash",
                "state",
                "attempts",
                "cancel_requested",
                "result_id",
                "result_reused",
                "created_at",
            )
        ),
    )
    features = sa.table(
        "features",
        *(
            sa.column(c)
            for c in ("result_id", "job_id", "kind", "signature", "vector", "boundary", "endpoints")
        ),
    )
    with get_engine(url).begin() as connection:
        for i, (order, success) in enumerate([(10, True), (5, True), (10, False)]):
            key = f"legacy-{i}"
            connection.execute(
                results.insert().values(
                    id=key,
                    spec_hash=key,
                    solver_version="t",
                    success=success,
                    status="s",
                    message="",
                    residuals=sa.literal({}, sa.JSON()),
                    timings=sa.literal({}, sa.JSON()),
                    document=sa.literal({}, sa.JSON()),
                    created_at=now,
                )
            )
            connection.execute(
                jobs.insert().values(
                    id=key,
                    spec=sa.literal({}, sa.JSON()),
                    spec_hash=key,
                    solver_version="t",
                    label=f"lab-{i}",
                    model="planar2",
                    cost="msd",
                    fresh=False,
                    request_hash=key,
                    state="succeeded" if success else "failed",
                    attempts=1,
                    cancel_requested=False,
                    result_id=key,
                    result_reused=False,
                    created_at=now,
                )
            )
            connection.execute(
                features.insert().values(
                    result_id=key,
                    job_id=key,
                    kind="joint",
                    signature=f"jacobi/m3/N{order}/n2/v1",
                    vector=sa.literal([0.1 * i] * (2 * (order + 1)), sa.JSON()),
                    boundary=sa.literal(None, sa.JSON()),
                    endpoints=sa.literal([0.0, 0.1, 0.5, 0.6], sa.JSON()),
                )
            )


def _features(url: str) -> list[dict]:
    with get_engine(url).connect() as connection:
        return [
            dict(row._mapping)
            for row in connection.execute(sa.text("SELECT * FROM features ORDER BY job_id"))
        ]


def test_search_data_migrations(scratch_backend: Backend) -> None:
    """0003: the order leaves the signature for its own column; 0004: the filter columns;
    downgrades restore the signatures."""
    url = scratch_backend.database_url
    config = alembic_config(url)
    command.upgrade(config, "0002")
    _legacy_rows(url)
    command.upgrade(config, "0003")
    rows = _features(url)
    assert [(r["signature"], r["expansion_order"]) for r in rows] == [
        ("jacobi/m3/n2/v1", 10),
        ("jacobi/m3/n2/v1", 5),
        ("jacobi/m3/n2/v1", 10),
    ]
    assert [
        len(r["vector"] if isinstance(r["vector"], list) else json.loads(r["vector"])) for r in rows
    ] == [22, 12, 22]
    command.downgrade(config, "0002")
    assert [r["signature"] for r in _features(url)] == [
        "jacobi/m3/N10/n2/v1",
        "jacobi/m3/N5/n2/v1",
        "jacobi/m3/N10/n2/v1",
    ]
    # 0004: the job's filter columns copied to its features; those of failed results go
    command.upgrade(config, "0004")
    rows = _features(url)
    assert [
        (r["job_id"], r["label"], r["model"], r["cost_type"], r["key_version"]) for r in rows
    ] == [("legacy-0", "lab-0", "planar2", "msd", 0), ("legacy-1", "lab-1", "planar2", "msd", 0)]
    command.downgrade(config, "0002")
    assert [r["signature"] for r in _features(url)] == ["jacobi/m3/N10/n2/v1", "jacobi/m3/N5/n2/v1"]
    command.downgrade(config, "base")


def test_measured_features_migration(scratch_backend: Backend) -> None:
    """0008: measured movements' features lose the order from their signature and get the
    movement's labels (the search filters); on PostgreSQL their key; downgrade restores."""
    url = scratch_backend.database_url
    config = alembic_config(url)
    command.upgrade(config, "0007_fit_movements")
    now = datetime.now(UTC).replace(tzinfo=None)
    movements = sa.table(
        "movements",
        *(
            sa.column(c)
            for c in (
                "id",
                "label",
                "subject",
                "session",
                "trial",
                "model",
                "source",
                "samples",
                "units",
                "details",
                "created_at",
            )
        ),
    )
    features = sa.table(
        "movement_features",
        *(
            sa.column(c)
            for c in (
                "movement_id",
                "kind",
                "signature",
                "expansion_order",
                "vector",
                "projection",
                "endpoints",
            )
        ),
    )
    with get_engine(url).begin() as connection:
        connection.execute(
            movements.insert().values(
                id="m1",
                label="lab",
                subject="s1",
                session="d1",
                trial="7",
                model="planar2",
                source="trajectory",
                samples=sa.literal({}, sa.JSON()),
                units=sa.literal({}, sa.JSON()),
                details=sa.literal({}, sa.JSON()),
                created_at=now,
            )
        )
        for kind, sig, size in (
            ("joint", "jacobi/m3/N10/n2/v1", 22),
            ("hand_chord", "jacobi/m1/N8/n1/v1/chord", 9),
        ):
            connection.execute(
                features.insert().values(
                    movement_id="m1",
                    kind=kind,
                    signature=sig,
                    expansion_order=size // 2 - 1 if kind == "joint" else 8,
                    vector=sa.literal([0.5] * size, sa.JSON()),
                    projection=sa.literal({}, sa.JSON()),
                    endpoints=sa.literal([0.0, 0.1, 0.5, 0.6], sa.JSON()),
                )
            )
    command.upgrade(config, "0008")
    postgres = url.startswith("postgresql")
    key = ", knn_key IS NOT NULL AS keyed" if postgres else ""
    with get_engine(url).connect() as connection:
        rows = [
            dict(r._mapping)
            for r in connection.execute(
                sa.text(
                    "SELECT signature, subject, session, trial, label, model, key_version"
                    f"{key} FROM movement_features ORDER BY kind DESC"
                )
            )
        ]
    expected = [("jacobi/m3/n2/v1",), ("jacobi/m1/n1/v1/chord",)]
    assert [(r["signature"],) for r in rows] == expected
    assert all(
        (r["subject"], r["session"], r["trial"], r["label"], r["model"], r["key_version"])
        == ("s1", "d1", "7", "lab", "planar2", 0)
        for r in rows
    )
    if postgres:  # 8 leading coefficients: the order-8 hand path (9) has them, as the joint
        assert [r["keyed"] for r in rows] == [True, True]
    command.downgrade(config, "0007_fit_movements")
    with get_engine(url).connect() as connection:
        signatures = (
            connection.execute(
                sa.text("SELECT signature FROM movement_features ORDER BY kind DESC")
            )
            .scalars()
            .all()
        )
    assert signatures == ["jacobi/m3/N10/n2/v1", "jacobi/m1/N8/n1/v1/chord"]
    command.downgrade(config, "base")
