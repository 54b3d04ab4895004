"""The store on PostgreSQL (several replicas share one): migrations, a build, the active pointer.

Runs when ``GRASP_TEST_POSTGRES_URL`` names a database it may wipe (``.ci/run`` starts a local
server for it through scripts/postgres-test-server.sh); skipped otherwise.
"""

from __future__ import annotations

import os

import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import text

from offline.build import BuildParams, run_build
from offline.grid import GridSpec
from service.core.table.grasp_table import GraspTable
from service.store import db, repository
from service.store.models import Base

URL = os.environ.get("GRASP_TEST_POSTGRES_URL", "")
pytestmark = pytest.mark.skipif(
    not URL, reason="GRASP_TEST_POSTGRES_URL is not set (no PostgreSQL server to test against)"
)


@pytest.fixture
def url() -> str:
    engine = db.make_engine(URL)
    with engine.begin() as connection:
        connection.execute(text("DROP SCHEMA public CASCADE"))
        connection.execute(text("CREATE SCHEMA public"))
    engine.dispose()
    return URL


def test_migrations_round_trip_and_match_the_models(url: str) -> None:
    db.upgrade_to_head(url)
    db.downgrade(url, "base")
    db.upgrade_to_head(url)
    engine = db.make_engine(url)
    with engine.connect() as connection:
        context = MigrationContext.configure(connection, opts={"compare_type": True})
        assert compare_metadata(context, Base.metadata) == []
    engine.dispose()


def test_two_builds_and_replicas_follow_the_pointer(url: str) -> None:
    grid = GridSpec(0.004, 0.06, 0.008, 0.02, 0.1, 0.008)
    first, _ = run_build(
        BuildParams(grid=grid, off_grid_samples=10, workers=1, physics_samples=0), url
    )
    second, _ = run_build(
        BuildParams(grid=grid, off_grid_samples=10, workers=1, physics_samples=0), url
    )
    replicas = [db.make_session_factory(db.make_engine(url)) for _ in range(2)]
    for factory in replicas:
        with factory.begin() as session:
            assert repository.active_version(session, "allegro_right") == second
    with replicas[0].begin() as session:
        repository.activate(session, "allegro_right", first)  # rollback by one replica
    tables = []
    for factory in replicas:
        with factory.begin() as session:
            version = repository.active_version(session, "allegro_right")
            assert version == first
            tables.append(
                GraspTable.from_store(
                    repository.get_table_set(session, version),
                    repository.load_regions(session, version),
                )
            )
    assert tables[0].locate(0.02, 0.05) == tables[1].locate(0.02, 0.05)
    assert tables[0].locate(0.02, 0.05).feasible


def test_job_creation_is_serialised_across_replicas(url: str) -> None:
    import threading
    import time

    from service.store.errors import JobAlreadyRunning

    db.upgrade_to_head(url)
    first = db.make_session_factory(db.make_engine(url))
    second = db.make_session_factory(db.make_engine(url))
    created = threading.Event()

    def slow_creator() -> None:
        with first.begin() as session:
            repository.create_job(session, "allegro_right", {})
            created.set()
            time.sleep(0.5)

    thread = threading.Thread(target=slow_creator)
    thread.start()
    created.wait(5)
    with pytest.raises(JobAlreadyRunning), second.begin() as session:
        repository.create_job(session, "allegro_right", {})
    thread.join()


def test_replicas_migrating_an_empty_database_at_once_all_succeed(url: str) -> None:
    """Replicas started together (compose.yaml) all migrate at start: the advisory lock in
    migrations/env.py makes them take turns instead of racing to create the same tables.
    Separate processes, as replicas are (Alembic's context is one per process)."""
    import subprocess
    import sys
    import time

    code = (
        "import os, sys, time\n"
        "from service.store import db\n"
        "time.sleep(max(0.0, float(sys.argv[1]) - time.time()))  # all start at once\n"
        "db.upgrade_to_head(os.environ['URL'])\n"
    )
    at = time.time() + 3.0  # after every interpreter has imported the store
    env = {**os.environ, "URL": url}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(at)], env=env, stderr=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    failures = []
    for proc in procs:
        _, err = proc.communicate(timeout=120)
        if proc.returncode != 0:
            failures.append(err.strip().splitlines()[-1:])
    assert failures == []
    engine = db.make_engine(url)
    with engine.connect() as connection:
        current = MigrationContext.configure(connection).get_current_revision()
    engine.dispose()
    assert current == db.head_revision()
