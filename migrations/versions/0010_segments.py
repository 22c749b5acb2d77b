"""Measured movements cut from a recording: columns of ``movements``.

Revision ID: 0010_segments
Revises: 0009
Create Date: 2026-12-24

``segment``: the movement's index among those found in its trial by ``segment: "auto"``
(``NULL``: the trial or window as a whole). ``upload_id``: shared by the movements made
from one uploaded file (``GET /v1/movements?upload_id=``). ``warnings``: what the checks
found (not at rest at an end, several speed peaks, out of its plane, ...), a list of
``{code, message, ...}`` objects that fits read.
"""

from __future__ import annotations

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0010_segments"
down_revision: str | None = "0009"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("movements") as batch:
        batch.add_column(sa.Column("segment", sa.Integer(), nullable=True))
        batch.add_column(sa.Column("upload_id", sa.String(36), nullable=True))
        batch.add_column(sa.Column("warnings", sa.JSON(), nullable=False, server_default="[]"))
        batch.create_index("ix_movements_upload", ["upload_id", "segment"])


def downgrade() -> None:
    with op.batch_alter_table("movements") as batch:
        batch.drop_index("ix_movements_upload")
        for column in ("warnings", "upload_id", "segment"):
            batch.drop_column(column)
