"""Table sets keep the hand model they were built with, and may end ``cancelled``.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-16

``table_sets.hand_model`` is the hand model document the set was built and fitted with; a
server refuses to serve a set whose model differs from the one it solves with. Existing sets get
the model of their hand's row where its SHA-256 still matches the one recorded for the set (the
row was rewritten by every build, so older sets may have none: they are then not served).
``status`` gains ``cancelled``, for sets whose build was cancelled (they were ``failed``).
"""

import hashlib
from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None

_STATUS = "ck_table_sets_status"


def _status_check(values: Sequence[str]) -> str:
    return f"status IN ({', '.join(repr(v) for v in values)})"


def upgrade() -> None:
    with op.batch_alter_table("table_sets") as batch:
        batch.add_column(sa.Column("hand_model", sa.Text(), nullable=True))
        batch.drop_constraint(op.f(_STATUS), type_="check")
        batch.create_check_constraint(
            op.f(_STATUS), _status_check(("building", "ready", "failed", "cancelled"))
        )
    connection = op.get_bind()
    hands = connection.execute(sa.text("SELECT name, model_json FROM hands")).all()
    for name, model_json in hands:
        connection.execute(
            sa.text(
                "UPDATE table_sets SET hand_model = :model "
                "WHERE hand = :hand AND hand_sha256 = :sha"
            ),
            {
                "model": model_json,
                "hand": name,
                "sha": hashlib.sha256(model_json.encode()).hexdigest(),
            },
        )


def downgrade() -> None:
    op.execute("UPDATE table_sets SET status = 'failed' WHERE status = 'cancelled'")
    with op.batch_alter_table("table_sets") as batch:
        batch.drop_constraint(op.f(_STATUS), type_="check")
        batch.create_check_constraint(op.f(_STATUS), _status_check(("building", "ready", "failed")))
        batch.drop_column("hand_model")
