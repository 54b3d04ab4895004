"""The running service: store, in-memory tables, build runner and the background poller.

Created by the app's lifespan (``AppState.start``), nothing at import. Start-up order: migrate
the store (Alembic), fail jobs whose builder died while no server watched, load the active
table sets, start the default build if nothing is served (``GRASP_BUILD_ON_START``), then
poll: every ``GRASP_TABLE_POLL_SECONDS`` reap finished or dead builds and pick up a newly
active set (a build finishing, a rollback, a build run from the CLI by another process).
"""

from __future__ import annotations

import logging
import threading

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from service.api.jobs import BuildRunner
from service.api.metrics import Metrics
from service.api.served import ServedTable, shipped_hands
from service.api.table_cache import TableCache
from service.settings import Settings
from service.store import db
from service.store.errors import JobAlreadyRunning

log = logging.getLogger("service")


class AppState:
    def __init__(self, settings: Settings, engine: Engine, metrics: Metrics) -> None:
        self.settings = settings
        self.engine = engine
        self.factory: sessionmaker[Session] = db.make_session_factory(engine)
        self.metrics = metrics
        self.tables = TableCache(self.factory, shipped_hands(), metrics)
        self.runner = BuildRunner(settings, self.factory, metrics)
        self._stop = threading.Event()
        self._poller: threading.Thread | None = None

    @classmethod
    def start(cls, settings: Settings, metrics: Metrics) -> AppState:
        db.upgrade_to_head(settings.database_url)
        state = cls(settings, db.make_engine(settings.database_url), metrics)
        state.runner.reap()
        state.tables.refresh()
        if settings.build_on_start:
            state.first_build()
        state._poller = threading.Thread(target=state._poll, name="table-poller", daemon=True)
        state._poller.start()
        log.info(
            "service started",
            extra={"tables": state.tables.versions(), "database": _safe_url(settings)},
        )
        return state

    def first_build(self) -> None:
        """Start the default hand's build when it has no active set and none is running."""
        hand = self.settings.default_hand
        if self.tables.get(hand) is not None or self.runner.note is not None:
            return
        try:
            job = self.runner.start(hand)
        except JobAlreadyRunning:
            return
        log.info("no active table set: started the default build", extra={"job": job.id})

    def served(self, hand: str) -> ServedTable | None:
        return self.tables.get(hand)

    def tick(self) -> None:
        """One poll: reap builds, pick up a newly active table set."""
        self.runner.reap()
        self.tables.refresh()

    def _poll(self) -> None:
        while not self._stop.wait(self.settings.table_poll_seconds):
            try:
                self.tick()
            except Exception:  # a locked or unreachable store: keep serving, retry
                log.exception("poll failed")

    def stop(self) -> None:
        self._stop.set()
        if self._poller is not None:
            self._poller.join(timeout=10)
        self.runner.stop()
        self.engine.dispose()


def _safe_url(settings: Settings) -> str:
    from sqlalchemy.engine import make_url

    return make_url(settings.database_url).render_as_string(hide_password=True)
