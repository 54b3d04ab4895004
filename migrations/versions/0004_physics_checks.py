"""Table sets keep their physics checks: every sampled grasp's MuJoCo result and a summary.

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-16

The build checks a sample of each set's grasps in MuJoCo before publishing
(``offline/physics.py``): ``physics_checks`` holds one row per checked grasp, and
``table_sets.physics`` the summary (parameters, held fractions overall, per direction and per
region) that ``GET /tables/{version}`` shows and that every answer quotes for its region. Sets
built before have no rows and a NULL summary: their answers say ``physics: null``.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    with op.batch_alter_table("table_sets") as batch:
        batch.add_column(sa.Column("physics", sa.JSON(none_as_null=True), nullable=True))
    op.create_table(
        "physics_checks",
        sa.Column("table_set_version", sa.Integer(), nullable=False),
        sa.Column("i", sa.Integer(), nullable=False),
        sa.Column("j", sa.Integer(), nullable=False),
        sa.Column("height", sa.Double(), nullable=False),
        sa.Column("width", sa.Double(), nullable=False),
        sa.Column("region", sa.Integer(), nullable=True),
        sa.Column("held", sa.Boolean(), nullable=False),
        sa.Column("static_ok", sa.Boolean(), nullable=False),
        sa.Column("directions", sa.JSON(none_as_null=True), nullable=False),
        sa.Column("penetration", sa.Double(), nullable=True),
        sa.Column("reason", sa.Text(), nullable=True),
        sa.ForeignKeyConstraint(
            ["table_set_version"],
            ["table_sets.version"],
            name=op.f("fk_physics_checks_table_set_version_table_sets"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("table_set_version", "i", "j", name=op.f("pk_physics_checks")),
    )


def downgrade() -> None:
    op.drop_table("physics_checks")
    with op.batch_alter_table("table_sets") as batch:
        batch.drop_column("physics")
