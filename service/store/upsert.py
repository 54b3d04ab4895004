"""INSERT-or-UPDATE of one row by its key, as one statement where the database has one.

Why: the active-set pointer must flip in a single statement, so that two concurrent
activations cannot both find no row and both insert. SQLite and PostgreSQL have
``INSERT ... ON CONFLICT DO UPDATE``; other databases get UPDATE, then INSERT if nothing
matched, in the same transaction.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, cast

from sqlalchemy import CursorResult, insert, update
from sqlalchemy.dialects import postgresql, sqlite
from sqlalchemy.orm import Session

from service.store.models import Base


def upsert(
    session: Session,
    model: type[Base],
    values: Mapping[str, Any],
    *,
    key: Sequence[str],
    changing: Sequence[str],
) -> None:
    """Insert ``values`` as a row of ``model``, or, if a row with the same ``key`` columns
    exists, set its ``changing`` columns from ``values``."""
    changes = {name: values[name] for name in changing}
    dialect = session.get_bind().dialect.name
    if dialect in ("sqlite", "postgresql"):
        dialect_insert = sqlite.insert if dialect == "sqlite" else postgresql.insert
        statement = dialect_insert(model).values(dict(values))
        session.execute(statement.on_conflict_do_update(index_elements=list(key), set_=changes))
        return
    _update_then_insert(session, model, values, key, changes)


def _update_then_insert(
    session: Session,
    model: type[Base],
    values: Mapping[str, Any],
    key: Sequence[str],
    changes: Mapping[str, Any],
) -> None:
    table = model.__table__
    match = [table.c[name] == values[name] for name in key]
    result = cast(CursorResult[Any], session.execute(update(model).where(*match).values(changes)))
    if result.rowcount == 0:
        session.execute(insert(model).values(dict(values)))
