"""The running service: store, in-memory tables, kernels, build runner and the background poller.

Created by the app's lifespan (``AppState.start``), nothing at import. Start-up order: migrate
the store (Alembic), write the shipped hands into it, read the stored hands and load the active
table sets, start compiling (or loading) the kernels in a thread, meanwhile import the shipped
table set of each hand of the build order that has none active (``service.shipped_tables``),
fail jobs whose builder died while no server watched, load the new sets, start the default build
if nothing is served (``GRASP_BUILD_ON_START``), then poll: every ``GRASP_TABLE_POLL_SECONDS``
reap finished or dead builds, pick up newly stored hands and newly active sets (a build
finishing, a rollback, a build or a hand import run from the CLI by another process), start the
default build again when it failed (:mod:`service.api.autobuild`) and then, one at a time, the
builds of the ``GRASP_BUILD_HANDS`` that have no table set. The service is ready once its
kernels are and the default hand has a table set.
"""

from __future__ import annotations

import gc
import logging
import os
import sys
import threading
from collections.abc import Callable
from datetime import datetime
from typing import TypeVar

import anyio.to_thread
from anyio import CapacityLimiter
from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from service.api import autobuild
from service.api.errors import ApiError
from service.api.jobs import BuildRunner
from service.api.metrics import Metrics
from service.api.served import HandContext, HandRegistry, KnownHand, ServedTable
from service.api.table_cache import TableCache
from service.core.hand.model import HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE, GRASP_TYPES
from service.core.warmup import KernelLoadWatch, is_warm, warm_kernels
from service.core.warmup import progress as kernel_progress
from service.settings import Settings
from service.shipped_tables import import_shipped_sets
from service.store import db, repository
from service.store.errors import JobAlreadyRunning
from service.store.models import utcnow

log = logging.getLogger("service")

Result = TypeVar("Result")
SWITCH_INTERVAL = 0.001  # s


class AppState:
    def __init__(
        self, settings: Settings, engine: Engine, metrics: Metrics, *, tune: bool = False
    ) -> None:
        self.settings = settings
        self.engine = engine
        self.factory: sessionmaker[Session] = db.make_session_factory(engine)
        self.metrics = metrics
        self.tables = TableCache(self.factory, HandRegistry(), metrics)
        self.runner = BuildRunner(settings, self.factory, metrics)
        self.outlook = autobuild.BuildOutlook(None, 0, None)  # the default hand's build
        self.kernels_ready = threading.Event()
        self.kernel_error: str | None = None
        self._stop = threading.Event()
        self._poller: threading.Thread | None = None
        self._late_loads: KernelLoadWatch | None = None
        self._heavy: CapacityLimiter | None = None
        self._searches: CapacityLimiter | None = None
        self._tune = tune
        self.started_at: datetime = utcnow()
        self._next_build_lock = threading.Lock()
        # (hand, grasp type) still to build after the default hand's planar set, in order:
        # GRASP_BUILD_TYPES of the default hand, then of each GRASP_BUILD_HANDS hand
        self._pending_builds: list[tuple[str, str]] = settings.build_plan()

    @classmethod
    def start(cls, settings: Settings, metrics: Metrics, *, tune: bool = False) -> AppState:
        """With ``tune`` (the server process, not an app embedded in a test or a program of
        its own) the process is tuned for serving: see :func:`tune_for_serving`."""
        if tune:
            tune_for_serving()
        db.upgrade_to_head(settings.database_url)
        state = cls(settings, db.make_engine(settings.database_url), metrics, tune=tune)
        with state.factory.begin() as session:
            changed = repository.sync_shipped_hands(session)
        if changed:
            log.info("shipped hands written to the store", extra={"hands": changed})
        state.tables.refresh_hands()  # for the warm-up; the sets load while the kernels do
        if is_warm(settings.default_hand):  # another app of this process did it already
            state._warm()
        else:  # not joined at stop: a compile cannot be interrupted, and a stop must be quick
            threading.Thread(target=state._warm, name="kernel-warmup", daemon=True).start()
        if settings.shipped_tables:  # while the kernels load (or compile)
            import_shipped_sets(state.factory, settings.build_order())
        state.runner.reap()
        state.tables.refresh()
        state._check_build_hands()
        if settings.build_on_start:
            state.start_default_build()
        state._read_outlook()
        if settings.build_on_start:
            state.start_next_build()
        state.kernels_ready.wait(settings.kernel_wait_seconds)
        state._poller = threading.Thread(target=state._poll, name="table-poller", daemon=True)
        state._poller.start()
        log.info(
            "service started",
            extra={"tables": state.tables.versions(), "database": _safe_url(settings)},
        )
        return state

    @property
    def hands(self) -> HandRegistry:
        """The stored hands this server knows (refreshed with the tables)."""
        return self.tables.hands

    # --- the default build, then GRASP_BUILD_HANDS -------------------------------------------

    def start_default_build(self) -> None:
        """Start the default hand's build unless it is served or a build is running."""
        hand = self.settings.default_hand
        if self.tables.get(hand) is not None:
            return
        try:
            job = self.runner.start(hand)
        except JobAlreadyRunning:
            return
        log.info("no active table set: started the default build", extra={"job": job.id})

    def _read_outlook(self) -> None:
        """The default hand's build, read while it has no table set (nothing needs it after)."""
        if self.tables.get(self.settings.default_hand) is not None:
            return
        with self.factory() as session:
            jobs = repository.recent_jobs(
                session, self.settings.default_hand, autobuild.history(self.settings)
            )
            self.outlook = autobuild.outlook(self.settings, jobs)

    def _retry_default_build(self) -> None:
        due = self.outlook.retry_at
        if due is None or due > utcnow() or self.tables.get(self.settings.default_hand):
            return
        log.info(
            "retrying the default build",
            extra={"failures": self.outlook.failures, "last": self.outlook.latest},
        )
        self.start_default_build()
        self._read_outlook()

    def _check_build_hands(self) -> None:
        for hand in self.settings.build_order():
            if self.hands.get(hand) is None:
                log.warning(
                    "GRASP_DEFAULT_HAND or GRASP_BUILD_HANDS names a hand the store does not "
                    "have; import it with `python -m offline hand import`",
                    extra={"hand": hand, "known": self.hands.names()},
                )

    def start_next_build(self) -> None:
        """Start the build of the next (hand, grasp type) of ``Settings.build_plan`` without
        a served table set, once per server start: only when no build runs and the default
        hand's build is not waiting for a retry (the default hand's planar set comes first).
        A set built by another worker or replica since this server started (its newest job is
        younger) is not built again."""
        if not self._pending_builds or not self._next_build_lock.acquire(blocking=False):
            return
        try:
            self._start_next_build()
        finally:
            self._next_build_lock.release()

    def _start_next_build(self) -> None:
        default = self.settings.default_hand
        if self.tables.get(default) is None and self.outlook.retry_at is not None:
            return
        with self.factory() as session:
            if repository.running_job(session) is not None:
                return
            for hand, kind in list(self._pending_builds):
                known = self.hands.get(hand)
                if (
                    self.tables.get(hand, kind) is not None
                    or known is None
                    or kind not in known.model.grasp_type_names
                ):
                    self._pending_builds.remove((hand, kind))
                    continue
                jobs = [
                    j
                    for j in repository.recent_jobs(session, hand, 2 * len(GRASP_TYPES))
                    if (j.params or {}).get("grasp_type", DEFAULT_GRASP_TYPE) == kind
                ]
                if jobs and jobs[0].created_at >= self.started_at:
                    self._pending_builds.remove((hand, kind))
                    continue
                break
            else:
                return
        try:
            job = self.runner.start(hand, {"grasp_type": kind})
        except JobAlreadyRunning:
            return  # another worker started a build meanwhile: try again at the next poll
        self._pending_builds.remove((hand, kind))
        log.info(
            "no active table set: started a GRASP_BUILD_HANDS build",
            extra={"job": job.id, "hand": hand, "grasp_type": kind},
        )

    # --- kernels ---------------------------------------------------------------------------

    def _warm_model(self) -> HandModel:
        """The hand the kernels are warmed with: the default one (every hand gives the kernels
        the same argument types, so any would do)."""
        known = self.hands.get(self.settings.default_hand)
        if known is not None:
            return known.model
        names = self.hands.names()
        if not names:
            raise RuntimeError("the store has no hand the solver can use")
        return self.hands.hands()[names[0]].model

    def _warm(self) -> None:
        try:
            seconds = warm_kernels(self._warm_model())
        except Exception as exc:  # a bug in the online path: never ready, and say why
            log.exception("compiling the kernels failed")
            self.kernel_error = f"{type(exc).__name__}: {exc}"
            return
        self.metrics.kernel_warmup_seconds.set(seconds)
        if self._tune:
            # Everything loaded so far (numba's compiled code, FastAPI, the tables) lives as
            # long as the process: out of the collector's sight, no collection walks it again.
            gc.freeze()
        self._late_loads = KernelLoadWatch(self.metrics.kernel_loads_after_ready.inc).start()
        self.kernels_ready.set()
        log.info("kernels ready", extra={"seconds": round(seconds, 3)})

    def require_kernels(self) -> None:
        """503 ``warming_up`` until every kernel of the request path is compiled or loaded."""
        if self.kernels_ready.is_set():
            return
        if self.kernel_error is not None:
            raise ApiError(503, "warming_up", f"compiling the kernels failed: {self.kernel_error}")
        raise ApiError(
            503,
            "warming_up",
            f"the server is loading its compiled kernels: {kernel_progress().describe()}; "
            "retry shortly",
            headers={"Retry-After": "5"},
        )

    # --- serving ---------------------------------------------------------------------------

    def heavy_threads(self) -> int:
        return self.settings.heavy_threads or os.cpu_count() or 1

    async def run_heavy(self, work: Callable[[], Result]) -> Result:
        """``work`` (a batch, an optimal search, a box) on a worker thread.

        Its kernels release the GIL, so the event loop answers table queries meanwhile; at most
        ``heavy_threads()`` run at once, so heavy requests queue rather than crowd the CPUs
        and the threadpool the other routes share.
        """
        if self._heavy is None:  # made here: a limiter belongs to the running event loop
            self._heavy = CapacityLimiter(self.heavy_threads())
        return await anyio.to_thread.run_sync(work, limiter=self._heavy)

    async def run_search(self, work: Callable[[], Result]) -> Result:
        """``work``, a table query's full search where its climb missed (few sizes, each a
        short search: docs/performance.md), on a worker thread: at most ``heavy_threads()`` at
        once, but under a limiter of their own, not queued behind the heavy requests (a
        10,000-item batch takes far longer), as a table query must not wait for them."""
        if self._searches is None:  # made here: a limiter belongs to the running event loop
            self._searches = CapacityLimiter(self.heavy_threads())
        return await anyio.to_thread.run_sync(work, limiter=self._searches)

    def served(self, hand: str, kind: str = DEFAULT_GRASP_TYPE) -> ServedTable | None:
        return self.tables.get(hand, kind)

    def why_not_served(self, hand: str) -> str:
        """Why ``hand`` has no table set, and what the server is doing about it."""
        view = self.outlook
        if hand != self.settings.default_hand:  # rare: read its newest job now
            with self.factory() as session:
                jobs = repository.recent_jobs(session, hand, 1)
            view = autobuild.BuildOutlook(autobuild.job_brief(jobs[0]) if jobs else None, 0, None)
        refused = self.tables.refused(hand)
        return autobuild.why_not_served(hand, view, self.settings, utcnow(), refused)

    def unknown_hand(self, hand: str, field: str = "hand") -> ApiError:
        known = ", ".join(self.hands.names())
        return ApiError(422, "unknown_hand", f"unknown hand {hand!r}; available: {known}", field)

    def known_hand(self, hand: str) -> KnownHand:
        """A hand the server knows; 422 ``unknown_hand`` otherwise."""
        known = self.hands.get(hand)
        if known is None:
            raise self.unknown_hand(hand)
        return known

    def hand_context(self, hand: str) -> HandContext:
        """The context (kernels' arrays) of a hand the server knows; 422 ``unknown_hand``
        otherwise."""
        return self.known_hand(hand).context

    def no_table(self, hand: str, kind: str = DEFAULT_GRASP_TYPE) -> ApiError:
        """The error for a hand without a served table set of grasp type ``kind``: 503
        ``no_table`` naming it and why (the default type: the server is not ready for the
        hand yet), 422 ``grasp_type_not_served`` for another type (it is served once built),
        or 422 ``unknown_hand`` when the store has no such hand (requests name hands freely;
        this is where an unknown one is found, off the path of a served one)."""
        known = self.hands.get(hand)
        if known is None:
            return self.unknown_hand(hand)
        if kind not in known.model.grasp_type_names:
            why = (
                f"hand {hand!r} does not do the {kind} grasp (its mapping file's grasp_types): "
                f"its types are {', '.join(known.model.grasp_type_names)}"
            )
            return ApiError(422, "grasp_type_not_served", why, "grasp_type")
        if kind != DEFAULT_GRASP_TYPE:
            refused = self.tables.refused(hand, kind)
            why = (
                f"hand {hand!r} has no active table set of grasp type {kind!r}"
                + (f" ({refused})" if refused else "")
                + f'; POST /admin/rebuild with {{"hand": "{hand}", "grasp_type": '
                f'"{kind}"}} builds one'
            )
            return ApiError(422, "grasp_type_not_served", why, "grasp_type")
        return ApiError(503, "no_table", self.why_not_served(hand))

    # --- the poller ------------------------------------------------------------------------

    def tick(self) -> None:
        """One poll: reap builds, pick up new hands and newly active table sets, retry the
        default build, start the next ``GRASP_BUILD_HANDS`` build."""
        self.runner.reap()
        self.tables.refresh()
        self._read_outlook()
        self._retry_default_build()
        if self.settings.build_on_start:
            self.start_next_build()

    def _poll(self) -> None:
        while not self._stop.wait(self.settings.table_poll_seconds):
            try:
                self.tick()
            except Exception:  # a locked or unreachable store: keep serving, retry
                log.exception("poll failed")

    def stop(self) -> None:
        self._stop.set()
        if self._late_loads is not None:
            self._late_loads.stop()
        if self._poller is not None:
            self._poller.join(timeout=10)
        self.runner.stop()
        self.engine.dispose()


def tune_for_serving() -> None:
    """Process-wide settings for a server: while heavy requests run Python on worker threads,
    the event loop waits for the GIL up to one switch interval each time it wants it back
    (5 ms by default); 1 ms keeps table answers quick beside them (bench/bench_load.py)."""
    sys.setswitchinterval(SWITCH_INTERVAL)


def _safe_url(settings: Settings) -> str:
    from sqlalchemy.engine import make_url

    return make_url(settings.database_url).render_as_string(hide_password=True)
