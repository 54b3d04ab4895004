"""A new active table set is picked up while clients query, with no failed request: a build
finishing through the API, and a rollback done by another process straight in the store."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import httpx
import pytest
import uvicorn
from sqlalchemy.orm import Session

from service.api.app import create_app
from service.settings import Settings
from service.store import db, repository
from service.store.models import Region, TableSet
from tests.api.conftest import TOKEN, kill_builders, make_settings, wait_for
from tests.api.minibuild import HAND, REBUILD

QUERY = {"height": 0.03, "width": 0.04}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def running_server(settings: Settings) -> Iterator[str]:
    """A real uvicorn server in a thread; its base URL."""
    app = create_app(settings)
    port = free_port()
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", lifespan="on")
    )
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    wait_for(lambda: server.started, timeout=30)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        kill_builders(app)
        server.should_exit = True
        thread.join(timeout=30)


class Clients:
    """Threads posting /grasp as fast as they can, recording versions and failures."""

    def __init__(self, base: str, n: int = 3) -> None:
        self.base = base
        self.stop = threading.Event()
        self.versions: list[list[int]] = [[] for _ in range(n)]
        self.failures: list[str] = []
        self.threads = [threading.Thread(target=self._run, args=(k,)) for k in range(n)]

    def _run(self, k: int) -> None:
        with httpx.Client(base_url=self.base, timeout=10) as http:
            while not self.stop.is_set():
                try:
                    r = http.post("/grasp", json=QUERY)
                except httpx.HTTPError as exc:
                    self.failures.append(repr(exc))
                    continue
                if r.status_code != 200:
                    self.failures.append(f"{r.status_code} {r.text[:200]}")
                else:
                    self.versions[k].append(r.json()["table_version"])

    def __enter__(self) -> Clients:
        for t in self.threads:
            t.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop.set()
        for t in self.threads:
            t.join()

    def seen(self) -> set[int]:
        return {v for vs in self.versions for v in vs}


def test_build_finishing_while_clients_query_switches_with_no_failure(
    seeded_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
    admin = {"Authorization": f"Bearer {TOKEN}"}
    with running_server(make_settings(seeded_url)) as base, Clients(base) as clients:
        wait_for(lambda: 1 in clients.seen())
        r = httpx.post(f"{base}/admin/rebuild", json=REBUILD, headers=admin)
        assert r.status_code == 202
        wait_for(lambda: 2 in clients.seen(), timeout=60)
        time.sleep(0.2)  # keep querying on the new set a moment
    assert clients.failures == []
    for versions in clients.versions:
        assert versions == sorted(versions)  # never back to the old set once on the new
        assert versions[0] == 1 and versions[-1] == 2


def test_rollback_by_another_process_is_picked_up(seeded_url: str) -> None:
    engine = db.make_engine(seeded_url)
    factory = db.make_session_factory(engine)
    with factory.begin() as session:  # a second ready set, as a CLI build would leave it
        table_set = repository.get_table_set(session, 1)
        regions = repository.load_regions(session, 1)
        version = _copy_set(session, table_set, regions)
    with running_server(make_settings(seeded_url)) as base, Clients(base) as clients:
        wait_for(lambda: 1 in clients.seen())
        with factory.begin() as session:
            repository.activate(session, HAND, version)
        wait_for(lambda: version in clients.seen())
        with factory.begin() as session:
            repository.activate(session, HAND, 1)  # and back: a rollback
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(v[-1] != 1 for v in clients.versions if v):
            time.sleep(0.05)
    engine.dispose()
    assert clients.failures == []
    assert all(v[-1] == 1 for v in clients.versions)


REGION_KEYS = ("index", "bounds", "coef_x", "coef_y", "coef_z", "max_error", "rms_error",
               "n_samples")  # fmt: skip


def _copy_set(session: Session, ts: TableSet, regions: Sequence[Region]) -> int:
    """A new ready set with the same rows as ``ts``, as another build would leave it."""
    version = repository.create_table_set(
        session, ts.hand, ts.params, ts.grid_heights, ts.grid_widths
    )
    repository.insert_samples(session, version, repository.load_sample_columns(session, ts.version))
    repository.insert_regions(
        session, version, [{k: getattr(r, k) for k in REGION_KEYS} for r in regions]
    )
    repository.finish_table_set(session, version, ts.stats, ts.timings, ts.domain, ts.partition)
    return version
