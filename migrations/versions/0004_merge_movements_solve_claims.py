"""Join the two heads of main: measured movements (0003_movements) and solve claims (0003).

Revision ID: 0004_merge
Revises: 0003, 0003_movements
Create Date: 2026-12-16

Both revisions branched from 0002 on separate branches; this empty merge revision makes
``upgrade head`` / ``downgrade base`` unambiguous again. It changes no schema.
"""

from __future__ import annotations

from collections.abc import Sequence

revision: str = "0004_merge"
down_revision: str | Sequence[str] | None = ("0003", "0003_movements")
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    pass


def downgrade() -> None:
    pass
