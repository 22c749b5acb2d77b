"""Search across orders: the feature signature without N, the order in its own column.

Revision ID: 0003
Revises: 0003_movements
Create Date: 2026-12-16

``features.expansion_order`` holds the order of each stored vector and ``features.signature``
loses its ``N<order>/`` part (``jacobi/m3/N10/n2/v1`` -> ``jacobi/m3/n2/v1``): the
coefficients are projections on orthogonal bases, so vectors of any two orders are compared
on their common leading coefficients (``service.domain.search``). Stored rows keep their vectors
(at the order they were computed at); new results store their joint features at the fixed
``solver.pipeline.FEATURE_ORDER``. The PostgreSQL key (the leading coefficients of each
coordinate, trigger ``armopt_features_cube``) does not depend on the order; the trigger now
keys vectors of any length (the key has 8 components, so cube's 100-dimension limit bounds
only the key) and leaves the key NULL for a vector with fewer leading coefficients than the
key (the search scans those rows exactly). Downgrade puts the order back into the signature
and 0002's trigger back.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import context, op

revision: str = "0003"
down_revision: str | None = "0003_movements"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_WITH_ORDER = re.compile(r"^(\w+/m\d+)/N(\d+)/(n\d+/v\d+)$")
_WITHOUT_ORDER = re.compile(r"^(\w+/m\d+)/(n\d+/v\d+)$")

features = sa.table(
    "features",
    sa.column("signature", sa.String()),
    sa.column("expansion_order", sa.Integer()),
)


#: Must match ``service.domain.search.key_index`` (KEY_SIZE = 8).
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


def _signatures() -> list[str]:
    connection = op.get_bind()
    return list(connection.execute(sa.select(features.c.signature).distinct()).scalars())


def upgrade() -> None:
    with op.batch_alter_table("features") as batch:
        batch.add_column(sa.Column("expansion_order", sa.Integer(), nullable=True))
    connection = op.get_bind()
    for old in _signatures():
        match = _WITH_ORDER.match(old)
        if match is None:
            continue
        connection.execute(
            features.update()
            .where(features.c.signature == old)
            .values(signature=f"{match[1]}/{match[3]}", expansion_order=int(match[2]))
        )
    with op.batch_alter_table("features") as batch:
        batch.alter_column("expansion_order", existing_type=sa.Integer(), nullable=False)
    if connection.dialect.name == "postgresql":
        op.execute(CUBE_TRIGGER)
        op.execute("UPDATE features SET vector = vector")  # re-key the stored rows


def downgrade() -> None:
    connection = op.get_bind()
    if connection.dialect.name == "postgresql":
        op.execute(context.script.get_revision("0002").module.CUBE_TRIGGER)
        op.execute("UPDATE features SET vector = vector")
    pairs = connection.execute(
        sa.select(features.c.signature, features.c.expansion_order).distinct()
    ).all()
    for sig, order in pairs:
        match = _WITHOUT_ORDER.match(sig)
        if match is None:
            continue
        connection.execute(
            features.update()
            .where(features.c.signature == sig, features.c.expansion_order == order)
            .values(signature=f"{match[1]}/N{order}/{match[2]}")
        )
    with op.batch_alter_table("features") as batch:
        batch.drop_column("expansion_order")
