"""Engines, sessions and schema migrations for the table store.

Why: every process (server, builder, tests) must open the store the same way. SQLite, the
embedded default, needs per-connection settings to be safe with a server reading while a build
writes: write-ahead logging (readers never block on the writer and never see uncommitted rows),
foreign keys (off by default in SQLite; cascades and the "active set cannot be deleted" rule
depend on them) and a busy timeout (a second writer waits instead of failing at once).

The schema is created and changed only by the Alembic migrations shipped in the ``migrations``
package. They are located from this file, not from the working directory or ``alembic.ini``,
so that migrating works the same from a checkout and from a non-editable install.

Transactions on SQLite use the sqlite3 driver's default ("legacy") mode: a transaction begins
at the first write, so a read-then-write never fails with SQLITE_BUSY_SNAPSHOT under WAL. The
cost, statements of a read-only session each seeing their own snapshot, does not matter here:
ready table sets are immutable and readers address them by version.
"""

from __future__ import annotations

import ast
import functools
import importlib.util
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sqlalchemy import Engine, create_engine, event, inspect, text
from sqlalchemy.engine import URL, make_url
from sqlalchemy.exc import DBAPIError
from sqlalchemy.orm import Session, sessionmaker

if TYPE_CHECKING:
    from alembic.config import Config


DEFAULT_DATABASE_URL = "sqlite:///./grasp.db"
DATABASE_URL_ENV = "GRASP_DATABASE_URL"
# A writer waits this long for another writer's transaction before giving up; a build's largest
# transaction (40,000 samples: ``bench/bench_store.py``, docs/performance.md) takes a small
# fraction of that, so the timeout only trips on a real hang.
SQLITE_BUSY_TIMEOUT_MS = 30_000


def database_url_from_env() -> str:
    """The store's URL: ``GRASP_DATABASE_URL``, else SQLite ``./grasp.db``."""
    return os.environ.get(DATABASE_URL_ENV) or DEFAULT_DATABASE_URL


def _sqlite_file(url: URL) -> Path | None:
    """The database file of a SQLite URL, or None for in-memory and ``file:`` URI databases."""
    database = url.database
    if not database or database == ":memory:" or database.startswith("file:"):
        return None
    return Path(database)


def _install_sqlite_pragmas(engine: Engine, *, foreign_keys: bool) -> None:
    @event.listens_for(engine, "connect")
    def _set_pragmas(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        try:
            # busy_timeout first: switching to WAL needs a lock another process may hold.
            cursor.execute(f"PRAGMA busy_timeout = {SQLITE_BUSY_TIMEOUT_MS}")
            cursor.execute("PRAGMA journal_mode = WAL")
            cursor.execute(f"PRAGMA foreign_keys = {'ON' if foreign_keys else 'OFF'}")
            # With WAL, NORMAL never corrupts the file; a power cut may lose the last commits,
            # which a rerun of the build restores. A killed process loses nothing committed.
            cursor.execute("PRAGMA synchronous = NORMAL")
        finally:
            cursor.close()


def make_engine(url: str, *, foreign_keys: bool = True) -> Engine:
    """An engine for ``url``; for SQLite with WAL, foreign keys and a busy timeout.

    For a file-based SQLite URL the parent directory of the file is created. ``foreign_keys``
    exists for the migrations only (SQLite table rebuilds must not fire cascades); leave it on.
    """
    sa_url = make_url(url)
    if sa_url.get_backend_name() != "sqlite":
        # pre_ping: a server's pooled connections survive a database restart.
        return create_engine(sa_url, pool_pre_ping=True)
    path = _sqlite_file(sa_url)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
    engine = create_engine(sa_url)
    _install_sqlite_pragmas(engine, foreign_keys=foreign_keys)
    return engine


def make_session_factory(engine: Engine) -> sessionmaker[Session]:
    """Sessions bound to ``engine``; use ``with factory.begin() as session:`` for one unit.

    Objects stay readable after commit (``expire_on_commit=False``): repository results are
    handed to response builders after the transaction has ended.
    """
    return sessionmaker(bind=engine, expire_on_commit=False)


def migrations_dir() -> Path:
    """The directory of the Alembic environment (``env.py``, ``versions/``).

    It sits next to the ``service`` package both in a checkout (the repository root) and in an
    install (site-packages, as the ``migrations`` package); the import system is the fallback.
    """
    candidate = Path(__file__).resolve().parents[2] / "migrations"
    if (candidate / "env.py").is_file():
        return candidate
    spec = importlib.util.find_spec("migrations")
    if spec is not None and spec.submodule_search_locations:
        for location in spec.submodule_search_locations:
            if (Path(location) / "env.py").is_file():
                return Path(location)
    raise FileNotFoundError(f"no Alembic migrations next to {candidate.parent} nor importable")


def alembic_config(url: str | None = None) -> Config:
    """An Alembic configuration built in code: no ``alembic.ini`` needed.

    Without ``url``, ``migrations/env.py`` falls back to ``GRASP_DATABASE_URL``.
    """
    from alembic.config import Config

    config = Config()
    config.set_main_option("script_location", str(migrations_dir()))
    config.set_main_option("path_separator", "os")
    if url is not None:
        # ConfigParser interpolation: a literal '%' (e.g. in an encoded password) is '%%'.
        config.set_main_option("sqlalchemy.url", url.replace("%", "%%"))
    return config


_REVISION_LINE = re.compile(r"^(down_)?revision\b[^=]*=\s*(.+)$", re.MULTILINE)


@functools.cache
def head_revision_from_files() -> str:
    """The newest revision in ``migrations/versions/``, read from the files' ``revision`` and
    ``down_revision`` lines (the one no other revision follows), without importing Alembic:
    its imports are a large share of a restart (tests/store/test_migrations.py checks that
    this is Alembic's own head)."""
    revisions: set[str] = set()
    parents: set[str] = set()
    for path in (migrations_dir() / "versions").glob("*.py"):
        for down, value in _REVISION_LINE.findall(path.read_text()):
            literal = ast.literal_eval(value.strip())
            if down:
                parents.update([literal] if isinstance(literal, str) else literal or [])
            else:
                revisions.add(literal)
    heads = revisions - parents
    if len(heads) != 1:
        raise RuntimeError(f"the migrations have {len(heads)} heads: {sorted(heads)}")
    return heads.pop()


def upgrade_to_head(url: str) -> None:
    """Create or migrate the schema at ``url`` to the newest revision (nothing to do, and no
    Alembic, where it is there already)."""
    if _stored_revisions(url) == [head_revision_from_files()]:
        return
    from alembic import command

    command.upgrade(alembic_config(url), "head")


def _stored_revisions(url: str) -> list[str] | None:
    """The revisions in Alembic's version table at ``url``; None where it has none (a new
    store) or cannot be read, which leaves the decision to Alembic."""
    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            if not inspect(connection).has_table("alembic_version"):
                return None
            rows = connection.execute(text("SELECT version_num FROM alembic_version"))
            return sorted(str(r[0]) for r in rows)
    except DBAPIError:
        return None
    finally:
        engine.dispose()


def downgrade(url: str, rev: str) -> None:
    """Migrate the schema at ``url`` down to revision ``rev`` (``"base"``: drop everything)."""
    from alembic import command

    command.downgrade(alembic_config(url), rev)


def head_revision() -> str | None:
    """The newest revision shipped with the code, as Alembic finds it."""
    from alembic.script import ScriptDirectory

    return ScriptDirectory.from_config(alembic_config()).get_current_head()


def current_revision(url: str) -> str | None:
    """The revision the schema at ``url`` is at (None: not migrated)."""
    from alembic.runtime.migration import MigrationContext

    engine = make_engine(url)
    try:
        with engine.connect() as connection:
            return MigrationContext.configure(connection).get_current_revision()
    finally:
        engine.dispose()
