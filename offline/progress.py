"""A build's progress as log lines: one per phase, and within a phase one every
``PROGRESS_STEP`` of the build or ``PROGRESS_SECONDS``, whichever comes first.

Why lines and not a progress bar: the builder's stderr is the server's log (JSON lines by
default), where a bar's carriage returns would make one endless line; a line every few seconds
also shows that a long silent step (a cold kernel compile) is still going.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

log = logging.getLogger("offline.build")
PROGRESS_STEP = 0.1  # of the whole build
PROGRESS_SECONDS = 5.0


class ProgressLog:
    """``progress_log(fraction, phase)`` after each step (``milestone``: a new phase, always
    logged); ``tick()`` now and then (the heartbeat's thread) repeats the state when due."""

    def __init__(
        self,
        job_id: str,
        step: float = PROGRESS_STEP,
        seconds: float = PROGRESS_SECONDS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.job_id = job_id
        self.step = step
        self.seconds = seconds
        self._clock = clock
        self._lock = threading.Lock()  # steps come from the build, ticks from the heartbeat
        self._fraction = 0.0
        self._phase: str | None = None
        self._logged_fraction: float | None = None
        self._logged_at = 0.0

    def __call__(self, fraction: float, phase: str | None, *, milestone: bool = True) -> None:
        with self._lock:
            self._fraction, self._phase = fraction, phase
            last = self._logged_fraction
            if milestone or last is None or fraction >= last + self.step or self._due():
                self._emit()

    def tick(self) -> None:
        with self._lock:
            if self._logged_fraction is not None and self._due():
                self._emit()

    def _due(self) -> bool:
        return self._clock() - self._logged_at >= self.seconds

    def _emit(self) -> None:
        self._logged_fraction, self._logged_at = self._fraction, self._clock()
        log.info(
            "build progress",
            extra={"job": self.job_id, "progress": round(self._fraction, 3), "phase": self._phase},
        )
