"""Search at a million: filter columns inside the KNN index, fitted keys and their versions.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16

On every database: ``features.label``, ``features.model``, ``features.cost_type`` (the
job's, back-filled from ``jobs``: the search filters without a join), ``features.key_version``
(0: the leading-coefficient key) and the table ``search_projections`` (per signature and
kind, versioned: the fitted orthonormal keys of ``service.domain.search_keys``). Features of failed
results, which the search never returned, are deleted (they are not stored any more).

On PostgreSQL: the GiST index ``ix_features_knn`` becomes
``(signature, kind, key_version, knn_key, label, model, cost_type, endpoints_cube)``
(btree_gist for the scalar columns), so the KNN scan checks the filters inside the index;
``ix_features_unkeyed`` lists the rows without a key; the trigger ``features_key_reset`` puts
an inserted row, or one whose vector changes, on key version 0 (the trigger
``features_cube`` writes its leading-coefficient key); its ``WHEN`` clause spares the
plpgsql call for the usual insert, already on version 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

KEY_RESET = """
CREATE OR REPLACE FUNCTION armopt_features_key_reset() RETURNS trigger LANGUAGE plpgsql AS $$
BEGIN
    NEW.key_version := 0;
    RETURN NEW;
END
$$
"""

KNN_INDEX = (
    "CREATE INDEX ix_features_knn ON features USING gist "
    "(signature, kind, key_version, knn_key, label, model, cost_type, endpoints_cube)"
)


def upgrade() -> None:
    with op.batch_alter_table("features") as batch:
        batch.add_column(sa.Column("label", sa.String(200), nullable=False, server_default=""))
        batch.add_column(sa.Column("model", sa.String(40), nullable=False, server_default=""))
        batch.add_column(sa.Column("cost_type", sa.String(40), nullable=False, server_default=""))
        batch.add_column(sa.Column("key_version", sa.Integer(), nullable=False, server_default="0"))
    features = sa.table(
        "features",
        sa.column("job_id", sa.String()),
        sa.column("result_id", sa.String()),
        sa.column("label", sa.String()),
        sa.column("model", sa.String()),
        sa.column("cost_type", sa.String()),
    )
    jobs = sa.table(
        "jobs",
        sa.column("id", sa.String()),
        sa.column("label", sa.String()),
        sa.column("model", sa.String()),
        sa.column("cost", sa.String()),
    )
    results = sa.table("results", sa.column("id", sa.String()), sa.column("success", sa.Boolean()))
    connection = op.get_bind()
    connection.execute(
        features.delete().where(
            features.c.result_id.in_(sa.select(results.c.id).where(results.c.success.is_(False)))
        )
    )
    job = jobs.c.id == features.c.job_id
    connection.execute(
        features.update().values(
            label=sa.select(jobs.c.label).where(job).scalar_subquery(),
            model=sa.select(jobs.c.model).where(job).scalar_subquery(),
            cost_type=sa.select(jobs.c.cost).where(job).scalar_subquery(),
        )
    )
    op.create_table(
        "search_projections",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column("signature", sa.String(100), nullable=False),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("version", sa.Integer(), nullable=False),
        sa.Column("prefix_order", sa.Integer(), nullable=False),
        sa.Column("mean", sa.JSON(), nullable=False),
        sa.Column("components", sa.JSON(), nullable=False),
        sa.Column("fit", sa.JSON(), nullable=False),
        sa.Column("recall", sa.JSON(), nullable=True),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
    )
    op.create_index(
        "ix_search_projections_version",
        "search_projections",
        ["signature", "kind", "version"],
        unique=True,
    )
    if connection.dialect.name == "postgresql":
        op.execute("DROP INDEX IF EXISTS ix_features_knn")
        op.execute(KNN_INDEX)
        op.execute(
            "CREATE INDEX ix_features_unkeyed ON features (signature, kind) WHERE knn_key IS NULL"
        )
        op.execute(KEY_RESET)
        op.execute(
            "CREATE TRIGGER features_key_reset BEFORE INSERT OR UPDATE OF vector, signature "
            "ON features FOR EACH ROW WHEN (NEW.key_version <> 0) "
            "EXECUTE FUNCTION armopt_features_key_reset()"
        )


def downgrade() -> None:
    connection = op.get_bind()
    if connection.dialect.name == "postgresql":
        op.execute("DROP TRIGGER IF EXISTS features_key_reset ON features")
        op.execute("DROP FUNCTION IF EXISTS armopt_features_key_reset()")
        op.execute("DROP INDEX IF EXISTS ix_features_unkeyed")
        op.execute("DROP INDEX IF EXISTS ix_features_knn")
        # back to the leading-coefficient keys of every row (0003's trigger)
        op.execute("UPDATE features SET vector = vector WHERE key_version <> 0")
        op.execute("CREATE INDEX ix_features_knn ON features USING gist (signature, kind, knn_key)")
    op.drop_index("ix_search_projections_version", table_name="search_projections")
    op.drop_table("search_projections")
    with op.batch_alter_table("features") as batch:
        for column in ("key_version", "cost_type", "model", "label"):
            batch.drop_column(column)
