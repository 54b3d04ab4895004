"""The schema comes from the migrations alone: they round trip and agree with the models."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, text
from sqlalchemy.exc import IntegrityError

from service.store import db
from service.store.models import Base

REPO_ROOT = Path(__file__).resolve().parents[2]
TABLES = {
    "hands",
    "table_sets",
    "samples",
    "regions",
    "build_jobs",
    "active_table_sets",
    "physics_checks",
}


@pytest.fixture
def url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'store.db'}"


def _tables(url: str) -> set[str]:
    engine = db.make_engine(url)
    try:
        return set(inspect(engine).get_table_names()) - {"alembic_version"}
    finally:
        engine.dispose()


def test_upgrade_downgrade_upgrade_round_trip(url: str) -> None:
    db.upgrade_to_head(url)
    assert _tables(url) == TABLES
    assert db.current_revision(url) == db.head_revision()

    db.downgrade(url, "base")
    assert _tables(url) == set()
    assert db.current_revision(url) is None

    db.upgrade_to_head(url)
    assert _tables(url) == TABLES
    assert db.current_revision(url) == db.head_revision()


def test_migrated_schema_matches_models(url: str) -> None:
    db.upgrade_to_head(url)
    engine = db.make_engine(url)
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        differences = compare_metadata(context, Base.metadata)
    engine.dispose()
    assert differences == []


def test_the_head_read_from_the_files_is_alembics() -> None:
    assert db.head_revision_from_files() == db.head_revision()


def _upgrade_imports_alembic(url: str) -> bool:
    """Whether ``db.upgrade_to_head(url)``, in a fresh interpreter, imported Alembic."""
    code = (
        "import sys; from service.store import db; "
        f"db.upgrade_to_head({url!r}); print('alembic' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO_ROOT
    ).stdout
    return out.strip() == "True"


def test_a_store_behind_the_head_is_migrated_and_one_at_it_is_left_alone(url: str) -> None:
    command.upgrade(db.alembic_config(url), "0004")
    assert _upgrade_imports_alembic(url)  # behind: migrated by Alembic
    assert db.current_revision(url) == db.head_revision()
    assert not _upgrade_imports_alembic(url)  # at the head: a query, no Alembic


def test_one_linear_history() -> None:
    script = ScriptDirectory.from_config(db.alembic_config())
    assert len(script.get_heads()) == 1
    assert [rev.revision for rev in script.walk_revisions()][-1] == "0001"


def test_migrations_do_not_depend_on_the_working_directory(
    url: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # no alembic.ini, no migrations/ here
    db.upgrade_to_head(url)
    assert _tables(url) == TABLES


def test_env_takes_the_url_from_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    target = tmp_path / "from_env" / "grasp.db"
    monkeypatch.setenv("GRASP_DATABASE_URL", f"sqlite:///{target}")
    command.upgrade(db.alembic_config(), "head")  # no URL in the configuration
    assert _tables(f"sqlite:///{target}") == TABLES


def test_default_url_is_grasp_db_in_the_working_directory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("GRASP_DATABASE_URL", raising=False)
    monkeypatch.chdir(tmp_path)
    command.upgrade(db.alembic_config(), "head")
    assert (tmp_path / "grasp.db").is_file()
    assert _tables(f"sqlite:///{tmp_path / 'grasp.db'}") == TABLES


def test_sqlite_connections_use_wal_foreign_keys_and_busy_timeout(url: str) -> None:
    db.upgrade_to_head(url)
    engine = db.make_engine(url)
    with engine.connect() as connection:
        assert connection.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert connection.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        busy = connection.exec_driver_sql("PRAGMA busy_timeout").scalar()
        assert busy == db.SQLITE_BUSY_TIMEOUT_MS
    engine.dispose()


def test_make_engine_creates_the_parent_directory(tmp_path: Path) -> None:
    path = tmp_path / "a" / "b" / "store.db"
    engine = db.make_engine(f"sqlite:///{path}")
    with engine.connect() as connection:
        connection.exec_driver_sql("SELECT 1")
    engine.dispose()
    assert path.is_file()


def test_migrations_directory_ships_as_a_package() -> None:
    directory = db.migrations_dir()
    assert (directory / "__init__.py").is_file()
    assert (directory / "versions" / "__init__.py").is_file()
    assert (directory / "script.py.mako").is_file()


def test_0002_keeps_the_model_of_sets_whose_hand_row_still_matches(url: str) -> None:
    db.upgrade_to_head(url)
    db.downgrade(url, "0001")
    model = '{"name": "allegro_right"}'
    sha = hashlib.sha256(model.encode()).hexdigest()
    engine = db.make_engine(url)
    rows = (
        "INSERT INTO hands VALUES ('allegro_right', :model, :now, :now)",
        "INSERT INTO table_sets (version, hand, hand_sha256, status, created_at, params, "
        "grid_heights, grid_widths, n_samples, n_feasible, n_regions) VALUES "
        "(1, 'allegro_right', :sha, 'ready', :now, '{}', '[0.01]', '[0.01]', 1, 1, 1), "
        "(2, 'allegro_right', :other, 'failed', :now, '{}', '[0.01]', '[0.01]', 0, 0, 0)",
    )
    with engine.begin() as connection:
        for row in rows:
            connection.execute(
                text(row), {"model": model, "sha": sha, "other": "0" * 64, "now": "2026-01-01"}
            )
    db.upgrade_to_head(url)
    with engine.begin() as connection:
        models = connection.execute(
            text("SELECT version, hand_model FROM table_sets ORDER BY version")
        ).all()
        assert [tuple(r) for r in models] == [(1, model), (2, None)]
        connection.execute(text("UPDATE table_sets SET status = 'cancelled' WHERE version = 2"))
        with pytest.raises(IntegrityError):
            connection.execute(text("UPDATE table_sets SET status = 'lost' WHERE version = 2"))
    db.downgrade(url, "0001")  # a cancelled set reads as failed in the older schema
    with engine.begin() as connection:
        status = connection.execute(text("SELECT status FROM table_sets WHERE version = 2"))
        assert status.scalar() == "failed"
    engine.dispose()


def test_0003_keeps_existing_hands_without_files_and_not_shipped(url: str) -> None:
    db.upgrade_to_head(url)
    db.downgrade(url, "0002")
    engine = db.make_engine(url)
    with engine.begin() as connection:
        connection.execute(
            text("INSERT INTO hands VALUES ('old_hand', '{}', :now, :now)"), {"now": "2026-01-01"}
        )
    db.upgrade_to_head(url)
    with engine.begin() as connection:
        row = connection.execute(text("SELECT urdf, mapping, shipped FROM hands")).one()
        assert tuple(row) == (None, None, 0)
    db.downgrade(url, "0002")
    with engine.connect() as connection:
        assert [c["name"] for c in inspect(connection).get_columns("hands")] == [
            "name",
            "model_json",
            "created_at",
            "updated_at",
        ]
        assert connection.execute(text("SELECT name FROM hands")).scalar() == "old_hand"
    engine.dispose()
