"""Measured movements: the tables ``movements`` and ``movement_features``.

Revision ID: 0003_movements
Revises: 0002
Create Date: 2026-12-16

A measured movement (``POST /v1/movements`` and the CSV/C3D upload) keeps its samples in SI
units, its labels (subject, session, trial) and how it was made; its coefficient vectors
(joint, hand path in the chord frame, paper's y(x) form) are rows of ``movement_features``
with the signature they are compared within, as ``features`` are for computed results.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003_movements"
down_revision: str | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "movements",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("subject", sa.String(100), nullable=False),
        sa.Column("session", sa.String(100), nullable=False),
        sa.Column("trial", sa.String(100), nullable=False),
        sa.Column("model", sa.String(40), nullable=False),
        sa.Column("source", sa.String(16), nullable=False),
        sa.Column("samples", sa.JSON(), nullable=False),
        sa.Column("units", sa.JSON(), nullable=False),
        sa.Column("details", sa.JSON(), nullable=False),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.CheckConstraint("source IN ('trajectory', 'hand_path')", name="ck_movements_source"),
    )
    op.create_index("ix_movements_created", "movements", ["created_at", "id"])
    op.create_table(
        "movement_features",
        sa.Column("id", sa.Integer(), primary_key=True, autoincrement=True),
        sa.Column(
            "movement_id",
            sa.String(36),
            sa.ForeignKey("movements.id", ondelete="CASCADE"),
            nullable=False,
        ),
        sa.Column("kind", sa.String(16), nullable=False),
        sa.Column("signature", sa.String(100), nullable=False),
        sa.Column("expansion_order", sa.Integer(), nullable=False),
        sa.Column("vector", sa.JSON(), nullable=False),
        sa.Column("projection", sa.JSON(), nullable=False),
        sa.Column("endpoints", sa.JSON(), nullable=True),
    )
    op.create_index("ix_movement_features_signature", "movement_features", ["signature", "kind"])
    op.create_index("ix_movement_features_movement", "movement_features", ["movement_id"])


def downgrade() -> None:
    op.drop_index("ix_movement_features_movement", table_name="movement_features")
    op.drop_index("ix_movement_features_signature", table_name="movement_features")
    op.drop_table("movement_features")
    op.drop_index("ix_movements_created", table_name="movements")
    op.drop_table("movements")
