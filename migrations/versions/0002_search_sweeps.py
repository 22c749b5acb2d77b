"""Movement search and sweeps: feature end points, the cube KNN index, sweeps.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-13

On every database: ``features.endpoints`` (start and end positions, flat, back-filled from
``features.boundary``), and the tables ``sweeps`` and ``sweep_points``.

On PostgreSQL only: the ``cube`` and ``btree_gist`` contrib extensions; ``features.knn_key``
and ``features.endpoints_cube`` (``cube`` values kept by a trigger: the key is the leading
coefficients of each coordinate, about 8 components, of vectors of at most cube's 100
dimensions, NULL for longer ones; the end points as a cube) and the GiST index
``ix_features_knn (signature, kind, knn_key)`` for KNN ordering by ``<->``
(docs/design.md section 5; the search's exact pruning on the key is in ``service.domain.search``).
These objects are not mapped by the ORM (``service.core.tables.POSTGRES_ONLY``).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

#: Must match ``service.domain.search.key_index`` (KEY_SIZE = 8).
CUBE_TRIGGER = """
CREATE OR REPLACE FUNCTION armopt_features_cube() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
    size int := json_array_length(NEW.vector);
    n int := coalesce(substring(NEW.signature from '/n([0-9]+)/')::int, 0);
    per int;
    lead int;
BEGIN
    IF size BETWEEN 1 AND 100 THEN
        IF n < 1 OR size % n <> 0 THEN
            n := 1;
        END IF;
        per := size / n;
        lead := least(per, ceil(8.0 / n)::int);
        NEW.knn_key := cube(ARRAY(
            SELECT (NEW.vector ->> (i * per + j))::float8
            FROM generate_series(0, n - 1) AS i, generate_series(0, lead - 1) AS j
            ORDER BY i, j));
    ELSE
        NEW.knn_key := NULL;
    END IF;
    IF NEW.endpoints IS NOT NULL AND json_typeof(NEW.endpoints) = 'array'
            AND json_array_length(NEW.endpoints) BETWEEN 1 AND 100 THEN
        NEW.endpoints_cube := cube(ARRAY(
            SELECT e::float8 FROM json_array_elements_text(NEW.endpoints) WITH ORDINALITY
                AS x(e, i) ORDER BY i));
    ELSE
        NEW.endpoints_cube := NULL;
    END IF;
    RETURN NEW;
END
$$
"""


def _endpoints(kind: str, boundary: object) -> list[float] | None:
    """The flat start and end positions of a stored boundary (see service.domain.features)."""
    if not isinstance(boundary, dict):
        return None
    start, end = boundary.get("start"), boundary.get("end")
    if start is None or end is None:
        return None
    if kind == "joint":  # rows of derivatives: q, dq, ...
        start = start[0] if start and isinstance(start[0], list) else start
        end = end[0] if end and isinstance(end[0], list) else end
    return [float(v) for v in [*start, *end]]


def upgrade() -> None:
    with op.batch_alter_table("features") as batch:
        batch.add_column(sa.Column("endpoints", sa.JSON(), nullable=True))

    features = sa.table(
        "features",
        sa.column("id", sa.Integer()),
        sa.column("kind", sa.String()),
        sa.column("boundary", sa.JSON()),
        sa.column("endpoints", sa.JSON()),
    )
    connection = op.get_bind()
    rows = connection.execute(sa.select(features.c.id, features.c.kind, features.c.boundary))
    for row in rows.all():
        connection.execute(
            features.update()
            .where(features.c.id == row.id)
            .values(endpoints=_endpoints(row.kind, row.boundary))
        )

    op.create_table(
        "sweeps",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("base", sa.JSON(), nullable=False),
        sa.Column("parameters", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
    )
    op.create_table(
        "sweep_points",
        sa.Column(
            "sweep_id",
            sa.String(36),
            sa.ForeignKey("sweeps.id", ondelete="CASCADE"),
            primary_key=True,
        ),
        sa.Column("position", sa.Integer(), primary_key=True, autoincrement=False),
        sa.Column("values", sa.JSON(), nullable=False),
        sa.Column("job_id", sa.String(36), sa.ForeignKey("jobs.id"), nullable=False),
    )
    op.create_index("ix_sweep_points_job_id", "sweep_points", ["job_id"])

    if connection.dialect.name == "postgresql":
        op.execute("CREATE EXTENSION IF NOT EXISTS cube")
        op.execute("CREATE EXTENSION IF NOT EXISTS btree_gist")
        op.execute("ALTER TABLE features ADD COLUMN knn_key cube, ADD COLUMN endpoints_cube cube")
        op.execute(CUBE_TRIGGER)
        op.execute(
            "CREATE TRIGGER features_cube BEFORE INSERT OR UPDATE OF vector, signature, endpoints "
            "ON features FOR EACH ROW EXECUTE FUNCTION armopt_features_cube()"
        )
        op.execute("UPDATE features SET vector = vector")  # fill the cubes of existing rows
        op.execute("CREATE INDEX ix_features_knn ON features USING gist (signature, kind, knn_key)")


def downgrade() -> None:
    connection = op.get_bind()
    if connection.dialect.name == "postgresql":
        op.execute("DROP INDEX IF EXISTS ix_features_knn")
        op.execute("DROP TRIGGER IF EXISTS features_cube ON features")
        op.execute("DROP FUNCTION IF EXISTS armopt_features_cube()")
        op.execute("ALTER TABLE features DROP COLUMN knn_key, DROP COLUMN endpoints_cube")
        # The extensions stay: other databases objects may use them.
    op.drop_index("ix_sweep_points_job_id", table_name="sweep_points")
    op.drop_table("sweep_points")
    op.drop_table("sweeps")
    with op.batch_alter_table("features") as batch:
        batch.drop_column("endpoints")
