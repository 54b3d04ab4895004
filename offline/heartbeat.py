"""A build's heartbeat: a thread that reports the job alive for the whole build.

Why a thread: the server declares a job dead after ``GRASP_JOB_STALE_SECONDS`` without a
heartbeat, so a beat tied to progress dies in any long step (compiling the kernels on a cold
cache, a long gap-filling pass). The thread beats every
``HEARTBEAT_SECONDS`` with the phase and progress the build last set; "alive" then means "the
process runs", never "it finished a step". When a beat finds the job ended elsewhere (cancelled
through the API, failed by the watchdog) the thread interrupts the build: SIGTERM to the main
thread, whose handler raises :class:`BuildCancelled`. With a :class:`ProgressLog` the
progress also goes to the log, and the beats keep repeating it there through a long step.
"""

from __future__ import annotations

import logging
import signal
import threading
from types import FrameType, TracebackType
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from offline.progress import ProgressLog
from service.store import repository
from service.store.errors import JobNotFound
from service.store.models import JobState

log = logging.getLogger("offline.build")
HEARTBEAT_SECONDS = 1.0  # well inside GRASP_JOB_STALE_SECONDS (60 s by default)
_ENDED_ELSEWHERE = (JobState.CANCELLED.value, JobState.FAILED.value)


class BuildCancelled(Exception):
    """The build was asked to stop (SIGTERM, Ctrl-C, or its job was ended elsewhere)."""

    # Raised by a signal handler in the middle of a log write, it must still end the build
    # (service.logs.UninterruptedStreamHandler re-raises it instead of reporting it).
    interrupts_logging = True


class Heartbeat:
    """``with Heartbeat(factory, job_id) as beat:`` runs the build; ``beat(progress, phase)``
    sets what the next beats report (``milestone=False`` for a step within a phase, which the
    progress log may skip). Inside, SIGTERM raises :class:`BuildCancelled`."""

    def __init__(
        self,
        factory: sessionmaker[Session],
        job_id: str,
        interval: float | None = None,
        progress_log: ProgressLog | None = None,
    ) -> None:
        self.factory = factory
        self.job_id = job_id
        self.interval = HEARTBEAT_SECONDS if interval is None else interval
        self.progress_log = progress_log
        self.ended_as: str | None = None  # the job's state when a beat found it ended
        self._report: tuple[float, str | None] = (0.0, None)
        self._stop = threading.Event()
        self._interrupt_lock = threading.Lock()  # a stopped heartbeat never interrupts
        self._interrupted = False  # a SIGTERM has been turned into BuildCancelled already
        self._thread = threading.Thread(target=self._run, name=f"heartbeat-{job_id}", daemon=True)
        self._main = threading.main_thread().ident
        self._previous: Any = None

    def __call__(
        self, progress: float, phase: str | None = None, *, milestone: bool = True
    ) -> None:
        self._report = (min(max(progress, 0.0), 1.0), phase)  # one assignment: thread-safe
        if self.progress_log is not None:
            self.progress_log(self._report[0], phase, milestone=milestone)

    def __enter__(self) -> Heartbeat:
        self.beat()  # in the main thread: a job ended already raises here, nothing installed
        self._previous = signal.signal(signal.SIGTERM, self._on_sigterm)
        self._thread.start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()
        signal.signal(signal.SIGTERM, self._previous)

    def stop(self) -> None:
        """Stop beating. The build calls it before it ends its own job, so that no beat takes
        that end for one made elsewhere; after it returns no beat interrupts the build."""
        with self._interrupt_lock:
            self._stop.set()
        if self._thread.is_alive() and threading.get_ident() != self._thread.ident:
            self._thread.join(timeout=10 * self.interval)

    def _on_sigterm(self, signum: int, frame: FrameType | None) -> None:
        # Once only: a second SIGTERM (the server's and the heartbeat's can both come) must not
        # break off the clean-up the first one started, such as stopping the worker pool.
        if self._interrupted:
            return
        self._interrupted = True
        if self.ended_as is not None:
            raise BuildCancelled(f"job {self.job_id} was {self.ended_as} elsewhere")
        raise BuildCancelled("stopped by SIGTERM")

    def beat(self) -> None:
        """One heartbeat now; interrupts the build if its job has ended elsewhere."""
        progress, phase = self._report
        try:
            with self.factory.begin() as session:
                state = repository.heartbeat(session, self.job_id, progress, phase)
        except JobNotFound:
            state = JobState.CANCELLED.value  # the job row is gone: nobody wants the result
        if state not in _ENDED_ELSEWHERE or self.ended_as is not None:
            return
        if threading.get_ident() == self._main or self._main is None:
            self.ended_as = state
            raise BuildCancelled(f"job {self.job_id} was {state} elsewhere")
        with self._interrupt_lock:
            if not self._stop.is_set() and not self._interrupted:
                self.ended_as = state
                signal.pthread_kill(self._main, signal.SIGTERM)

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            try:
                self.beat()
            except Exception as exc:  # a locked or unreachable store: beat again next time
                log.warning("heartbeat failed", extra={"job": self.job_id, "error": str(exc)})
            if self.ended_as is not None:
                return
            if self.progress_log is not None:
                self.progress_log.tick()
