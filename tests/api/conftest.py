"""Fixtures of the API tests: a migrated SQLite store holding the mini table set, and apps.

The seeded store (a real mini build, see ``minibuild``) is built once per session and copied
per test (a cheap file copy), so each test gets its own database. ``make_settings`` points the
build command at the fake builder, which speaks the builder's job protocol and can hang, crash
or ignore SIGTERM on demand.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.core.table.grasp_table import GraspTable
from service.settings import Settings
from service.store import db, repository
from tests.api.minibuild import HAND, build_mini

TOKEN = "test-admin-token"
FAKE_BUILDER = str(Path(__file__).with_name("fake_builder.py"))


def sqlite_url(path: Path) -> str:
    return f"sqlite:///{path}"


def make_settings(url: str, **overrides: Any) -> Settings:
    values: dict[str, Any] = {
        "database_url": url,
        "admin_token": TOKEN,
        "build_on_start": False,
        "build_types": ["planar"],  # the fake builder builds the mini planar set only
        "shipped_tables": False,  # tests seed or build their own (test_shipped_tables: imports)
        "table_poll_seconds": 0.05,
        "build_command": [sys.executable, FAKE_BUILDER],
        "cancel_grace_seconds": 1.0,
        "batch_limit": 50,
    }
    values.update(overrides)
    return Settings(**values)


@pytest.fixture(scope="session")
def seeded_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "seeded.db"
    build_mini(sqlite_url(path))
    return path


@pytest.fixture(scope="session")
def empty_template(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("template") / "empty.db"
    db.upgrade_to_head(sqlite_url(path))
    return path


def copy_store(template: Path, target: Path) -> str:
    """A copy of a template store (its WAL files too); its URL."""
    for suffix in ("", "-wal", "-shm"):
        source = template.with_name(template.name + suffix)
        if source.exists():
            shutil.copy(source, target.with_name(target.name + suffix))
    return sqlite_url(target)


@pytest.fixture
def seeded_url(seeded_template: Path, tmp_path: Path) -> str:
    """A store with the mini table set active as version 1."""
    return copy_store(seeded_template, tmp_path / "grasp.db")


@pytest.fixture
def empty_url(empty_template: Path, tmp_path: Path) -> str:
    return copy_store(empty_template, tmp_path / "grasp.db")


def kill_builders(app: Any) -> None:
    """End builder processes a test left running (a server never does: builds outlive it)."""
    for proc in app.state.grasp.runner.children():
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


KERNEL_TIMEOUT = 300.0  # s: compiling every kernel of a cold cache on a loaded machine


@contextlib.contextmanager
def serve(settings: Settings, *, warm: bool = True) -> Iterator[TestClient]:
    """A TestClient with the app's lifespan running (and, with ``warm``, its kernels ready);
    its builders are killed at the end."""
    with TestClient(create_app(settings)) as c:
        try:
            if warm:
                assert c.app.state.grasp.kernels_ready.wait(KERNEL_TIMEOUT), "kernels not ready"
            yield c
        finally:
            kill_builders(c.app)


@pytest.fixture
def client(seeded_url: str) -> Iterator[TestClient]:
    with serve(make_settings(seeded_url)) as c:
        yield c


@pytest.fixture(scope="module")
def shared_client(
    seeded_template: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[TestClient]:
    """One app for a module of read-only tests."""
    url = copy_store(seeded_template, tmp_path_factory.mktemp("shared") / "grasp.db")
    with serve(make_settings(url)) as c:
        yield c


@pytest.fixture
def admin() -> dict[str, str]:
    return {"Authorization": f"Bearer {TOKEN}"}


def wait_for(predicate: Callable[[], Any], timeout: float = 20.0, every: float = 0.05) -> Any:
    """Poll ``predicate`` until it returns something truthy; fail after ``timeout`` s."""
    import time

    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"condition not met within {timeout} s")
        time.sleep(every)


@pytest.fixture(scope="session")
def mini_table(seeded_template: Path) -> GraspTable:
    """The mini table set as the server loads it."""
    engine = db.make_engine(sqlite_url(seeded_template))
    try:
        with db.make_session_factory(engine)() as session:
            version = repository.active_version(session, HAND)
            assert version is not None
            return GraspTable.from_store(
                repository.get_table_set(session, version),
                repository.load_regions(session, version),
            )
    finally:
        engine.dispose()
