"""One solve per spec at a time: ``jobs.solve_claim`` and ``jobs.follows``.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-16

``solve_claim`` holds the spec hash of the one queued or running job that solves it (a
unique index: two API processes cannot both create the solve) and is cleared when that
job ends; an identical submission meanwhile becomes a job that ``follows`` it and takes its
result (``service.domain.jobs.submit``).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.add_column(sa.Column("solve_claim", sa.String(64), nullable=True))
        batch.add_column(sa.Column("follows", sa.String(36), nullable=True))
        batch.create_index("ux_jobs_solve_claim", ["solve_claim"], unique=True)
        batch.create_index("ix_jobs_follows", ["follows"])


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_index("ix_jobs_follows")
        batch.drop_index("ux_jobs_solve_claim")
        batch.drop_column("follows")
        batch.drop_column("solve_claim")
