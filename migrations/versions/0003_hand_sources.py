"""Hands keep the URDF and mapping file they were made from, and whether they are shipped.

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-17

A hand is its URDF plus a mapping file (docs/hands.md): ``hands.urdf`` and ``hands.mapping`` are
those two texts exactly as imported (``python -m offline hand import``), so that ``hand export``
and ``GET /hands/{name}/urdf`` give them back unchanged; ``model_json`` stays the model derived
from them, what the solver reads. ``shipped`` marks the hands that come with the service: the
server writes them at every start, and an imported hand may not take a shipped hand's name.
Existing rows (written by builds before hands were imported) get NULL texts and ``shipped``
false; the next start rewrites the shipped ones with their files.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("hands") as batch:
        batch.add_column(sa.Column("urdf", sa.Text(), nullable=True))
        batch.add_column(sa.Column("mapping", sa.Text(), nullable=True))
        batch.add_column(
            sa.Column("shipped", sa.Boolean(), server_default=sa.false(), nullable=False)
        )


def downgrade() -> None:
    with op.batch_alter_table("hands") as batch:
        batch.drop_column("shipped")
        batch.drop_column("mapping")
        batch.drop_column("urdf")
