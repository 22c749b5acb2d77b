"""Fits of cost mixtures to measured movements: the tables ``fits`` and ``fit_jobs``.

Revision ID: 0006_fits
Revises: 0005
Create Date: 2026-12-16
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006_fits"
down_revision: str | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "fits",
        sa.Column("id", sa.String(36), primary_key=True),
        sa.Column("label", sa.String(200), nullable=False),
        sa.Column("request", sa.JSON(), nullable=False),
        sa.Column("state", sa.String(16), nullable=False),
        sa.Column("phase", sa.String(16), nullable=False),
        sa.Column("progress", sa.JSON(), nullable=True),
        sa.Column("data", sa.JSON(), nullable=True),
        sa.Column("result", sa.JSON(), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("created_at", sa.DateTime(), nullable=False),
        sa.Column("finished_at", sa.DateTime(), nullable=True),
    )
    op.create_index("ix_fits_created", "fits", ["created_at", "id"])
    op.create_table(
        "fit_jobs",
        sa.Column(
            "fit_id",
            sa.String(36),
            sa.ForeignKey("fits.id", ondelete="CASCADE"),
            primary_key=True,
        ),
        sa.Column("position", sa.Integer(), primary_key=True, autoincrement=False),
        sa.Column("role", sa.String(16), nullable=False),
        sa.Column("weights", sa.JSON(), nullable=False),
        sa.Column("job_id", sa.String(36), sa.ForeignKey("jobs.id"), nullable=False),
    )
    op.create_index("ix_fit_jobs_job_id", "fit_jobs", ["job_id"])


def downgrade() -> None:
    op.drop_index("ix_fit_jobs_job_id", table_name="fit_jobs")
    op.drop_table("fit_jobs")
    op.drop_index("ix_fits_created", table_name="fits")
    op.drop_table("fits")
