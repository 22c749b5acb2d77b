"""Search: the keys of each active fitted projection in a table of their own, in key order.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-16

On PostgreSQL only: ``search_keys``, partitioned by ``projection_id`` (one partition
``search_keys_p<id>`` per active fitted projection, created and filled by
``service.domain.search_keys.build_key_table`` in Morton order of the keys, dropped when the
projection is retired), with the columns the KNN scan filters on (copied from
``features``) and the GiST index ``ix_search_keys_knn (knn_key, label)`` on every partition
(the label, the most selective filter, is checked inside the index; model, cost type and
end points on the partition's rows, which are in key order too: with all five columns in
the index an insert cost four times as much, 8-11k against 28-40k rows/s at 1e6, for the
same filtered query times). An R-tree filled in key order prunes several times
better than one filled in the random order rows arrive in (``features``' index), and
PostgreSQL's sorted GiST build needs a sort-support function ``cube`` does not have, so the
order comes from the fill. A row of a partition is used only while its feature still has the
partition's key version (``service.domain.search``), and deleting a feature deletes its keys.
"""

from __future__ import annotations

from collections.abc import Sequence

from alembic import op

revision: str = "0009"
down_revision: str | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    if op.get_bind().dialect.name != "postgresql":
        return
    op.execute(
        "CREATE TABLE search_keys ("
        "projection_id integer NOT NULL, "
        "feature_id integer NOT NULL REFERENCES features (id) ON DELETE CASCADE, "
        "knn_key cube NOT NULL, "
        "label varchar(200) NOT NULL DEFAULT '', "
        "model varchar(40) NOT NULL DEFAULT '', "
        "cost_type varchar(40) NOT NULL DEFAULT '', "
        "endpoints_cube cube, "
        "PRIMARY KEY (projection_id, feature_id)"
        ") PARTITION BY LIST (projection_id)"
    )
    op.execute("CREATE INDEX ix_search_keys_knn ON search_keys USING gist (knn_key, label)")


def downgrade() -> None:
    if op.get_bind().dialect.name == "postgresql":
        op.execute("DROP TABLE IF EXISTS search_keys CASCADE")
