"""The publication of a fit's task chain: its token and when its latest message was published.

Revision ID: 0011_fit_publishing
Revises: 0010_segments
Create Date: 2026-12-24

``fits.task_token``: the fit task chain that carries the fit on (each message carries it; a
message of another chain, a duplicate, is dropped). ``fits.enqueued_at``: when its latest
task message was published, empty while none is (the broker was down): the reaper
publishes such fits, and those whose chain stopped (``service.domain.fits.unpublished``).
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011_fit_publishing"
down_revision: str | None = "0010_segments"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("fits") as batch:
        batch.add_column(sa.Column("task_token", sa.String(36), nullable=True))
        batch.add_column(sa.Column("enqueued_at", sa.DateTime(), nullable=True))


def downgrade() -> None:
    with op.batch_alter_table("fits") as batch:
        for column in ("enqueued_at", "task_token"):
            batch.drop_column(column)
