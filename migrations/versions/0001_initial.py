"""Initial schema: hands, table sets, samples, regions, build jobs, the active-set pointer.

Revision ID: 0001
Revises:
Create Date: 2026-12-12

Migrations are frozen: they spell out their types instead of importing the models, so that a
later change to the models cannot change what this revision does. Timestamps are
``DateTime(timezone=True)``; the models' ``UTCDateTime`` only adds Python-side UTC handling.
"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0001"
down_revision: str | Sequence[str] | None = None
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    op.create_table(
        "hands",
        sa.Column("name", sa.String(length=64), nullable=False),
        sa.Column("model_json", sa.Text(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("updated_at", sa.DateTime(timezone=True), nullable=False),
        sa.PrimaryKeyConstraint("name", name=op.f("pk_hands")),
    )
    op.create_table(
        "table_sets",
        sa.Column("version", sa.Integer(), autoincrement=True, nullable=False),
        sa.Column("hand", sa.String(length=64), nullable=False),
        sa.Column("hand_sha256", sa.String(length=64), nullable=False),
        sa.Column("status", sa.String(length=16), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("grid_heights", sa.JSON(), nullable=False),
        sa.Column("grid_widths", sa.JSON(), nullable=False),
        sa.Column("stats", sa.JSON(), nullable=True),
        sa.Column("timings", sa.JSON(), nullable=True),
        sa.Column("domain", sa.JSON(), nullable=True),
        sa.Column("partition", sa.JSON(), nullable=True),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.Column("n_feasible", sa.Integer(), nullable=False),
        sa.Column("n_regions", sa.Integer(), nullable=False),
        sa.Column("job_id", sa.String(length=32), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.CheckConstraint(
            "status IN ('building', 'ready', 'failed')", name=op.f("ck_table_sets_status")
        ),
        sa.ForeignKeyConstraint(["hand"], ["hands.name"], name=op.f("fk_table_sets_hand_hands")),
        sa.PrimaryKeyConstraint("version", name=op.f("pk_table_sets")),
        sqlite_autoincrement=True,
    )
    op.create_index(op.f("ix_table_sets_hand"), "table_sets", ["hand"], unique=False)
    op.create_table(
        "active_table_sets",
        sa.Column("hand", sa.String(length=64), nullable=False),
        sa.Column("table_set_version", sa.Integer(), nullable=False),
        sa.Column("activated_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["hand"], ["hands.name"], name=op.f("fk_active_table_sets_hand_hands")
        ),
        sa.ForeignKeyConstraint(
            ["table_set_version"],
            ["table_sets.version"],
            name=op.f("fk_active_table_sets_table_set_version_table_sets"),
        ),
        sa.PrimaryKeyConstraint("hand", name=op.f("pk_active_table_sets")),
    )
    op.create_table(
        "build_jobs",
        sa.Column("id", sa.String(length=32), nullable=False),
        sa.Column("hand", sa.String(length=64), nullable=False),
        sa.Column("state", sa.String(length=16), nullable=False),
        sa.Column("params", sa.JSON(), nullable=False),
        sa.Column("progress", sa.Double(), nullable=False),
        sa.Column("message", sa.Text(), nullable=True),
        sa.Column("pid", sa.Integer(), nullable=True),
        sa.Column("heartbeat_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.Column("started_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("finished_at", sa.DateTime(timezone=True), nullable=True),
        sa.Column("error", sa.Text(), nullable=True),
        sa.Column("table_set_version", sa.Integer(), nullable=True),
        sa.CheckConstraint(
            "state IN ('queued', 'running', 'succeeded', 'failed', 'cancelled')",
            name=op.f("ck_build_jobs_state"),
        ),
        sa.CheckConstraint("progress >= 0 AND progress <= 1", name=op.f("ck_build_jobs_progress")),
        sa.ForeignKeyConstraint(
            ["table_set_version"],
            ["table_sets.version"],
            name=op.f("fk_build_jobs_table_set_version_table_sets"),
            ondelete="SET NULL",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_build_jobs")),
    )
    op.create_table(
        "regions",
        sa.Column("table_set_version", sa.Integer(), nullable=False),
        sa.Column("index", sa.Integer(), nullable=False),
        sa.Column("bounds", sa.JSON(), nullable=False),
        sa.Column("coef_x", sa.JSON(), nullable=False),
        sa.Column("coef_y", sa.JSON(), nullable=False),
        sa.Column("coef_z", sa.JSON(), nullable=False),
        sa.Column("max_error", sa.JSON(), nullable=False),
        sa.Column("rms_error", sa.JSON(), nullable=False),
        sa.Column("n_samples", sa.Integer(), nullable=False),
        sa.ForeignKeyConstraint(
            ["table_set_version"],
            ["table_sets.version"],
            name=op.f("fk_regions_table_set_version_table_sets"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("table_set_version", "index", name=op.f("pk_regions")),
    )
    op.create_table(
        "samples",
        sa.Column("table_set_version", sa.Integer(), nullable=False),
        sa.Column("i", sa.Integer(), nullable=False),
        sa.Column("j", sa.Integer(), nullable=False),
        sa.Column("height", sa.Double(), nullable=False),
        sa.Column("width", sa.Double(), nullable=False),
        sa.Column("feasible", sa.Boolean(), nullable=False),
        sa.Column("status", sa.Integer(), nullable=False),
        sa.Column("region", sa.Integer(), nullable=True),
        sa.Column("ref_x", sa.Double(), nullable=True),
        sa.Column("ref_y", sa.Double(), nullable=True),
        sa.Column("ref_z", sa.Double(), nullable=True),
        sa.Column("q", sa.Double(), nullable=False),
        sa.Column("q_hand", sa.Double(), nullable=False),
        sa.Column("q_fingertips", sa.Double(), nullable=False),
        sa.Column("q_height", sa.Double(), nullable=False),
        sa.Column("allowed_height", sa.Double(), nullable=True),
        sa.Column("joints", sa.JSON(), nullable=True),
        sa.Column("q_table", sa.Double(), nullable=True),
        sa.Column("table_valid", sa.Boolean(), nullable=True),
        sa.ForeignKeyConstraint(
            ["table_set_version"],
            ["table_sets.version"],
            name=op.f("fk_samples_table_set_version_table_sets"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("table_set_version", "i", "j", name=op.f("pk_samples")),
    )


def downgrade() -> None:
    op.drop_table("samples")
    op.drop_table("regions")
    op.drop_table("build_jobs")
    op.drop_table("active_table_sets")
    op.drop_index(op.f("ix_table_sets_hand"), table_name="table_sets")
    op.drop_table("table_sets")
    op.drop_table("hands")
