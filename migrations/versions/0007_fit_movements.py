"""Fits from stored movements, and the claim of a fit's long step: columns of ``fits``.

Revision ID: 0007_fit_movements
Revises: 0006_fits
Create Date: 2026-12-16

``movement_id``: the stored measured movement a fit was made from (``GET /v1/fits?movement_id=``).
``claim_token``, ``worker``, ``heartbeat_at``, ``attempts``: the worker running the fit's
inline refinement beats ``heartbeat_at``; the reaper re-queues a fit whose beats stopped
(its worker was lost), and fails it after ``max_attempts`` lost runs (``service.domain.fits.reap``).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007_fit_movements"
down_revision: str | None = "0006_fits"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("fits") as batch:
        batch.add_column(sa.Column("movement_id", sa.String(36), nullable=True))
        batch.add_column(sa.Column("claim_token", sa.String(36), nullable=True))
        batch.add_column(sa.Column("worker", sa.String(200), nullable=True))
        batch.add_column(sa.Column("heartbeat_at", sa.DateTime(), nullable=True))
        batch.add_column(sa.Column("attempts", sa.Integer(), nullable=False, server_default="0"))
        batch.create_index("ix_fits_movement", ["movement_id"])


def downgrade() -> None:
    with op.batch_alter_table("fits") as batch:
        batch.drop_index("ix_fits_movement")
        for column in ("attempts", "heartbeat_at", "worker", "claim_token", "movement_id"):
            batch.drop_column(column)
