"""Who made a job: ``purpose`` (``user``, ``fit``, ``sweep``) on ``jobs`` and ``features``.

Revision ID: 0012_purpose
Revises: 0011_fit_publishing
Create Date: 2026-12-24

The grid and prediction jobs of fits and the points of sweeps are computed movements like
any other, but the default search leaves them out (``service.domain.search``: they filled
the computed store with a fit's own grid and took over the nearest list of every measured
movement). Existing rows: the jobs of ``fit_jobs`` are ``fit``, those of ``sweep_points``
``sweep``; a feature takes its job's purpose, and is ``user`` when a user job has its
result (a submission that reused a fit's solve).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0012_purpose"
down_revision: str | None = "0011_fit_publishing"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    for table in ("jobs", "features"):
        op.add_column(
            table,
            sa.Column("purpose", sa.String(8), nullable=False, server_default="user"),
        )
    op.execute("UPDATE jobs SET purpose = 'fit' WHERE id IN (SELECT job_id FROM fit_jobs)")
    op.execute(
        "UPDATE jobs SET purpose = 'sweep' "
        "WHERE purpose = 'user' AND id IN (SELECT job_id FROM sweep_points)"
    )
    op.execute(
        "UPDATE features SET purpose = (SELECT jobs.purpose FROM jobs "
        "WHERE jobs.id = features.job_id) "
        "WHERE job_id IN (SELECT id FROM jobs WHERE purpose <> 'user') "
        "AND result_id NOT IN (SELECT result_id FROM jobs "
        "WHERE purpose = 'user' AND result_id IS NOT NULL)"
    )


def downgrade() -> None:
    for table in ("features", "jobs"):
        op.drop_column(table, "purpose")
