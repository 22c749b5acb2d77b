"""Search: keys written by the inserter, nested key components, measured movements indexed.

Revision ID: 0008
Revises: 0007_fit_movements
Create Date: 2026-12-16

On every database: ``search_projections.component_orders`` (the prefix order each fitted
component reads: a query of lower order uses the components it has, ``service.domain.search``);
``movement_features`` gets the search columns of ``features`` (``label``, ``model`` and the
movement's ``subject``, ``session``, ``trial``, back-filled from ``movements``;
``key_version``) and its ``signature`` loses the order (``jacobi/m3/N10/n2/v1`` ->
``jacobi/m3/n2/v1``, as 0003 did for ``features``; the order is ``expansion_order``).

On PostgreSQL: the trigger ``features_cube`` fires on insert only for rows that come without
a key (``WHEN (NEW.knn_key IS NULL)``): ``service.domain.search_keys.store_features`` computes the
keys of a batch in numpy (the active fitted key, or the leading coefficients) and writes
them with COPY; the trigger still keys any other insert (version 0), and
``features_cube_update`` re-keys a row whose vector, signature or end points change (version
0), which replaces 0004's ``features_key_reset``. ``movement_features`` gets ``knn_key``,
``endpoints_cube``, the same triggers and the GiST index ``ix_movement_features_knn``
``(signature, kind, key_version, knn_key, label, model, subject, session, trial,
endpoints_cube)``, so measured movements are searched by the same exact KNN scan.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import context, op

revision: str = "0008"
down_revision: str | None = "0007_fit_movements"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_WITH_ORDER = re.compile(r"^(\w+/m\d+)/N\d+/(n\d+/v\d+(?:/chord)?)$")
_WITHOUT_ORDER = re.compile(r"^(\w+/m\d+)/(n\d+/v\d+(?:/chord)?)$")

#: The key of version 0 (must match ``service.domain.search.KeySpace.leading``) and the end-point
#: cube of a row of ``features`` or ``movement_features`` (the same column names).
CUBE_TRIGGER = """
CREATE OR REPLACE FUNCTION armopt_features_cube() RETURNS trigger LANGUAGE plpgsql AS $$
DECLARE
    size int := json_array_length(NEW.vector);
    n int := coalesce(substring(NEW.signature from '/n([0-9]+)/')::int, 0);
    per int;
    lead int;
BEGIN
    IF n < 1 OR size % n <> 0 THEN
        n := 1;
    END IF;
    per := size / n;
    lead := ceil(8.0 / n)::int;
    NEW.key_version := 0;
    IF size >= 1 AND per >= lead THEN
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

MEASURED_INDEX = (
    "CREATE INDEX ix_movement_features_knn ON movement_features USING gist "
    "(signature, kind, key_version, knn_key, label, model, subject, session, trial, "
    "endpoints_cube)"
)

LABELS = ("label", "model", "subject", "session", "trial")


def _triggers(table: str) -> None:
    op.execute(
        f"CREATE TRIGGER {table}_cube BEFORE INSERT ON {table} FOR EACH ROW "
        "WHEN (NEW.knn_key IS NULL) EXECUTE FUNCTION armopt_features_cube()"
    )
    op.execute(
        f"CREATE TRIGGER {table}_cube_update BEFORE UPDATE OF vector, signature, endpoints "
        f"ON {table} FOR EACH ROW EXECUTE FUNCTION armopt_features_cube()"
    )


def _resign(table: str, pattern: re.Pattern[str], new: str) -> None:
    """Rewrite the signatures of ``table`` that match ``pattern`` (only the order part)."""
    t = sa.table(table, sa.column("signature", sa.String()), sa.column("expansion_order"))
    connection = op.get_bind()
    pairs = connection.execute(sa.select(t.c.signature, t.c.expansion_order).distinct()).all()
    for sig, order in pairs:
        match = pattern.match(sig)
        if match is not None:
            connection.execute(
                t.update()
                .where(t.c.signature == sig, t.c.expansion_order == order)
                .values(signature=new.format(match[1], order, match[2]))
            )


def upgrade() -> None:
    with op.batch_alter_table("search_projections") as batch:
        batch.add_column(sa.Column("component_orders", sa.JSON(), nullable=True))
    with op.batch_alter_table("movement_features") as batch:
        for name in LABELS:
            size = 200 if name == "label" else 40 if name == "model" else 100
            batch.add_column(sa.Column(name, sa.String(size), nullable=False, server_default=""))
        batch.add_column(sa.Column("key_version", sa.Integer(), nullable=False, server_default="0"))
    features = sa.table("movement_features", sa.column("movement_id"), *map(sa.column, LABELS))
    movements = sa.table("movements", sa.column("id"), *map(sa.column, LABELS))
    same = movements.c.id == features.c.movement_id
    op.get_bind().execute(
        features.update().values(
            **{name: sa.select(movements.c[name]).where(same).scalar_subquery() for name in LABELS}
        )
    )
    _resign("movement_features", _WITH_ORDER, "{0}/{2}")
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP TRIGGER IF EXISTS features_key_reset ON features")
        op.execute("DROP FUNCTION IF EXISTS armopt_features_key_reset()")
        op.execute("DROP TRIGGER IF EXISTS features_cube ON features")
        op.execute(CUBE_TRIGGER)
        _triggers("features")
        op.execute("ALTER TABLE movement_features ADD COLUMN knn_key cube")
        op.execute("ALTER TABLE movement_features ADD COLUMN endpoints_cube cube")
        _triggers("movement_features")
        op.execute("UPDATE movement_features SET vector = vector")  # key the stored rows
        op.execute(MEASURED_INDEX)


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP INDEX IF EXISTS ix_movement_features_knn")
        for table in ("features", "movement_features"):
            op.execute(f"DROP TRIGGER IF EXISTS {table}_cube_update ON {table}")
            op.execute(f"DROP TRIGGER IF EXISTS {table}_cube ON {table}")
        op.execute("ALTER TABLE movement_features DROP COLUMN endpoints_cube")
        op.execute("ALTER TABLE movement_features DROP COLUMN knn_key")
        op.execute(context.script.get_revision("0003").module.CUBE_TRIGGER)
        op.execute(
            "CREATE TRIGGER features_cube BEFORE INSERT OR UPDATE OF vector, signature, "
            "endpoints ON features FOR EACH ROW EXECUTE FUNCTION armopt_features_cube()"
        )
        old = context.script.get_revision("0004").module
        op.execute(old.KEY_RESET)
        op.execute(
            "CREATE TRIGGER features_key_reset BEFORE INSERT OR UPDATE OF vector, signature "
            "ON features FOR EACH ROW WHEN (NEW.key_version <> 0) "
            "EXECUTE FUNCTION armopt_features_key_reset()"
        )
    _resign("movement_features", _WITHOUT_ORDER, "{0}/N{1}/{2}")
    with op.batch_alter_table("movement_features") as batch:
        for name in (*LABELS, "key_version"):
            batch.drop_column(name)
    with op.batch_alter_table("search_projections") as batch:
        batch.drop_column("component_orders")
