"""Grasp types: every table set is of one type, and each hand serves one set per type.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-22

A table set is built for one grasp type (``service.core.hand.roles.GRASP_TYPES``: pinch,
tripod, planar). ``table_sets.grasp_type`` says which; the sets built before are the paper's
grasp, ``planar``. The served pointer is per hand and type: ``active_table_sets`` gets the
type into its primary key, and every pointer there was a planar set's.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def _column() -> sa.Column[str]:
    return sa.Column("grasp_type", sa.String(length=16), nullable=False, server_default="planar")


def upgrade() -> None:
    with op.batch_alter_table("table_sets") as batch:
        batch.add_column(_column())
    with op.batch_alter_table("active_table_sets") as batch:
        batch.add_column(_column())
        batch.drop_constraint("pk_active_table_sets", type_="primary")
        batch.create_primary_key("pk_active_table_sets", ["hand", "grasp_type"])


def downgrade() -> None:
    # Only the planar pointers fit the old one-per-hand key.
    op.execute("DELETE FROM active_table_sets WHERE grasp_type != 'planar'")
    with op.batch_alter_table("active_table_sets") as batch:
        batch.drop_constraint("pk_active_table_sets", type_="primary")
        batch.create_primary_key("pk_active_table_sets", ["hand"])
        batch.drop_column("grasp_type")
    with op.batch_alter_table("table_sets") as batch:
        batch.drop_column("grasp_type")
