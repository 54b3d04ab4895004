"""Alembic environment of the table store.

Why this file is small: the URL and engine come from ``service.store.db`` so that migrations
open the database exactly as the service does (WAL from the first connection). The URL is the
configuration's ``sqlalchemy.url`` when set (``service.store.db.upgrade_to_head`` sets it),
else ``GRASP_DATABASE_URL``, else SQLite ``./grasp.db``. SQLite cannot alter most of a table in
place, so its migrations run in batch mode (copy, drop, rename), with foreign keys off so that
a rebuilt table does not fire cascades, and a foreign-key check afterwards.
"""

from __future__ import annotations

from logging.config import fileConfig

from alembic import context
from sqlalchemy import Connection, text
from sqlalchemy.engine import make_url

from service.store.db import database_url_from_env, make_engine
from service.store.models import Base

config = context.config
if config.config_file_name is not None:
    fileConfig(config.config_file_name, disable_existing_loggers=False)

target_metadata = Base.metadata
MIGRATE_LOCK_KEY = 0x6D696772  # any constant: names the advisory lock of migrating


def _url() -> str:
    return config.get_main_option("sqlalchemy.url") or database_url_from_env()


def _is_sqlite(url: str) -> bool:
    return make_url(url).get_backend_name() == "sqlite"


def run_migrations_offline() -> None:
    """Emit SQL to stdout (``alembic upgrade head --sql``) instead of executing it."""
    url = _url()
    context.configure(
        url=url,
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=_is_sqlite(url),
        dialect_opts={"paramstyle": "named"},
    )
    with context.begin_transaction():
        context.run_migrations()


def _run(connection: Connection) -> None:
    sqlite = connection.dialect.name == "sqlite"
    context.configure(
        connection=connection,
        target_metadata=target_metadata,
        render_as_batch=sqlite,
        compare_type=True,
    )
    with context.begin_transaction():
        if connection.dialect.name == "postgresql":
            # Replicas starting together migrate one after the other: the lock is held until
            # this transaction commits (PostgreSQL's DDL is transactional), and the revision is
            # read after it is taken, so the later one finds the schema at head.
            connection.execute(
                text("SELECT pg_advisory_xact_lock(:key)"), {"key": MIGRATE_LOCK_KEY}
            )
        context.run_migrations()
    if sqlite:
        violations = connection.execute(text("PRAGMA foreign_key_check")).fetchall()
        if violations:
            raise RuntimeError(f"foreign-key violations after migrating: {violations[:10]}")


def run_migrations_online() -> None:
    """Migrate the database: on a connection the caller passes in, else on ``_url()``."""
    connection = config.attributes.get("connection")
    if connection is not None:
        _run(connection)
        return
    engine = make_engine(_url(), foreign_keys=False)
    try:
        with engine.connect() as connection:
            _run(connection)
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
