"""Build jobs run as separate processes: start, cancel, and notice the ones that died.

The server creates the job row (``queued``) and spawns the builder, ``python -m offline build
--job-id ...`` by default (``GRASP_BUILD_COMMAND``), in a session of its own, so a crashed or
killed build never takes the server down and a server restart does not kill a build. The
store's URL (it may hold a password) reaches the builder in its environment
(``GRASP_DATABASE_URL``), never on its command line, which any local user can read.

The builder reports through its job row; the server only reads it, except to end a job: a
cancel (through the API, or a stopping server) ends it ``cancelled`` at once and then signals
the builder; a builder that is gone while its job still says queued or running ends it
``failed``. That is found two ways, each poll: our own child has exited (its exit code says
how), or any job's heartbeat is older than ``GRASP_JOB_STALE_SECONDS`` (a builder started by
another server or from the CLI). A job ends once (``repository.end_job``): whoever ends it
first decides its state, and the table set it was writing ends with it.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import subprocess
import threading
import time
from datetime import timedelta
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from service.api.metrics import Metrics
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.logs import FORMAT_ENV, LEVEL_ENV
from service.settings import Settings
from service.store import repository
from service.store.db import DATABASE_URL_ENV
from service.store.errors import TableSetImmutable
from service.store.models import BuildJob, JobState, TableSetStatus

SHUTDOWN_GRACE = 5.0  # s: how long a stopping server waits for its builds to cancel

log = logging.getLogger("service.jobs")

# What "has already ..." says of a job in each end state.
_ENDED: dict[str, str] = {
    JobState.SUCCEEDED: "succeeded",
    JobState.FAILED: "failed",
    JobState.CANCELLED: "been cancelled",
}


def already_ended(job_id: str, state: str) -> str:
    """The sentence refusing to cancel a job that has ended in ``state``."""
    return f"build job {job_id!r} has already {_ENDED.get(state, 'ended')}"


# Rebuild parameters → builder options (metres, except workers).
_OPTIONS = {
    "grasp_type": "--grasp-type",
    "resolution": "--resolution",
    "height_min": "--height-min",
    "height_max": "--height-max",
    "width_min": "--width-min",
    "width_max": "--width-max",
    "threshold": "--threshold",
    "workers": "--workers",
    "physics_samples": "--physics-samples",
    "min_held_fraction": "--min-held",
}


def _exit_text(code: int) -> str:
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        return f"the build process was killed by {name}"
    return f"the build process exited with code {code} without finishing its job"


class BuildRunner:
    def __init__(self, settings: Settings, factory: sessionmaker[Session], metrics: Metrics):
        self._settings = settings
        self._factory = factory
        self._metrics = metrics
        self._procs: dict[str, subprocess.Popen[bytes]] = {}
        self._lock = threading.Lock()  # one start at a time
        self._reap_lock = threading.Lock()  # the poller and cancel threads both reap

    # --- starting ------------------------------------------------------------------------

    def build_params(self, hand: str, overrides: dict[str, Any]) -> dict[str, Any]:
        params: dict[str, Any] = {
            "grasp_type": DEFAULT_GRASP_TYPE,
            "resolution": self._settings.build_resolution,
        }
        if self._settings.build_workers is not None:
            params["workers"] = self._settings.build_workers
        params.update({k: v for k, v in overrides.items() if v is not None and k in _OPTIONS})
        return params

    def command(self, job_id: str, hand: str, params: dict[str, Any]) -> list[str]:
        cmd = [*self._settings.build_command, "--hand", hand, "--job-id", job_id]
        for key, option in _OPTIONS.items():
            if key in params:
                cmd += [option, str(params[key])]
        if not params.get("activate", True):
            cmd.append("--no-activate")
        return cmd

    def environment(self) -> dict[str, str]:
        """The server's environment, with the store and the log settings it runs with (they
        may have been given in code): the builder's stderr is the server's log."""
        return {
            **os.environ,
            DATABASE_URL_ENV: self._settings.database_url,
            FORMAT_ENV: self._settings.log_format,
            LEVEL_ENV: self._settings.log_level,
        }

    def start(
        self, hand: str, overrides: dict[str, Any] | None = None, *, activate: bool = True
    ) -> BuildJob:
        """Create a queued job and spawn its builder; ``JobAlreadyRunning`` while one runs.
        With ``activate`` false the builder publishes the set without serving it."""
        params = self.build_params(hand, overrides or {})
        params["activate"] = activate
        with self._lock:
            self.reap()  # a dead build must not block the next one
            with self._factory.begin() as session:
                job = repository.create_job(session, hand, params)
            cmd = self.command(job.id, hand, params)
            try:
                proc = subprocess.Popen(
                    cmd, start_new_session=True, stdin=subprocess.DEVNULL, env=self.environment()
                )
            except OSError as exc:
                log.error("cannot start the builder", extra={"job": job.id, "error": str(exc)})
                job = self._finish(
                    job.id, JobState.FAILED, f"cannot start the builder {cmd[0]!r}: {exc}"
                )
                self._metrics.build_ended(job.state, job.started_at, job.finished_at)
                return job
            self._procs[job.id] = proc
            with self._factory.begin() as session:
                job = repository.update_job(session, job.id, pid=proc.pid)
        log.info("build started", extra={"job": job.id, "hand": hand, "pid": proc.pid, **params})
        return job

    # --- cancelling ----------------------------------------------------------------------

    def cancel(self, job_id: str, reason: str = "cancelled through the API") -> BuildJob:
        """End a queued or running build ``cancelled`` now, then stop its process: SIGTERM to
        our own builder (SIGKILL after ``GRASP_CANCEL_GRACE_SECONDS``); another server's or the
        CLI's builder stops at its next heartbeat. ``ValueError`` if it has already ended."""
        with self._factory.begin() as session:
            ended = repository.end_job(session, job_id, JobState.CANCELLED, error=reason)
            job = repository.get_job(session, job_id)
            if not ended:
                raise ValueError(already_ended(job_id, job.state))
            _end_sets(session, job)
        log.info("build cancelled", extra={"job": job_id, "reason": reason})
        proc = self._procs.get(job_id)
        if proc is not None:
            self._signal(proc, signal.SIGTERM)
            threading.Thread(
                target=self._await_exit, args=(job_id, proc), name=f"cancel-{job_id}", daemon=True
            ).start()
        return job

    @staticmethod
    def _signal(proc: subprocess.Popen[bytes], sig: signal.Signals) -> None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, sig)  # the builder and any worker processes it started

    def _await_exit(self, job_id: str, proc: subprocess.Popen[bytes]) -> None:
        try:
            proc.wait(timeout=self._settings.cancel_grace_seconds)
        except subprocess.TimeoutExpired:
            log.warning("build ignored SIGTERM; killing it", extra={"job": job_id})
            self._signal(proc, signal.SIGKILL)
            proc.wait()
        self.reap()

    # --- reaping -------------------------------------------------------------------------

    def _finish(self, job_id: str, state: JobState, error: str) -> BuildJob:
        """End a job whose process is gone, if it has not ended already; either way end the
        table set it left ``building`` (nobody will ever finish it)."""
        with self._factory.begin() as session:
            if repository.end_job(session, job_id, state, error=error):
                log.warning("build ended by the server", extra={"job": job_id, "state": state})
            job = repository.get_job(session, job_id)
            _end_sets(session, job)
        return job

    def reap(self) -> None:
        """End jobs whose process is gone; count our finished jobs by their end state."""
        with self._reap_lock:
            self._reap()

    def _reap(self) -> None:
        for job_id, proc in list(self._procs.items()):
            code = proc.poll()
            if code is None:
                continue
            self._procs.pop(job_id, None)
            job = self._finish(job_id, JobState.FAILED, _exit_text(code))
            self._metrics.build_ended(job.state, job.started_at, job.finished_at)
            log.info("build process ended", extra={"job": job_id, "code": code, "state": job.state})
        stale = timedelta(seconds=self._settings.job_stale_seconds)
        with self._factory.begin() as session:
            for job_id in repository.mark_stale_jobs_failed(session, stale):
                log.warning("build declared dead: no heartbeat", extra={"job": job_id})

    def children(self) -> list[subprocess.Popen[bytes]]:
        """Builder processes this server started that it has not reaped yet."""
        return list(self._procs.values())

    def stop(self) -> None:
        """Cancel the builds this server started: each job ends ``cancelled`` at once, its
        builder gets SIGTERM, and SIGKILL after ``SHUTDOWN_GRACE``. A stopping server leaves no
        build running, and a container's stop timeout (10 s by default) is not exceeded."""
        procs = dict(self._procs)
        stopped = []
        for job_id in procs:
            with contextlib.suppress(ValueError):  # it ended by itself meanwhile
                self.cancel(job_id, "cancelled: the server stopped")
                stopped.append(job_id)
        deadline = time.monotonic() + SHUTDOWN_GRACE
        for proc in procs.values():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                self._signal(proc, signal.SIGKILL)
                proc.wait()
        self.reap()
        for job_id in stopped:
            log.info("build stopped with the server", extra={"job": job_id})


def _end_sets(session: Session, job: BuildJob) -> None:
    """End the ``building`` table sets of an ended job as it ended: cancelled or failed."""
    status = TableSetStatus.CANCELLED if job.state == JobState.CANCELLED else TableSetStatus.FAILED
    for table_set in repository.list_table_sets(session, job.hand):
        if table_set.job_id == job.id and table_set.status == TableSetStatus.BUILDING:
            with contextlib.suppress(TableSetImmutable):
                repository.fail_table_set(
                    session, table_set.version, f"build {job.state}: {job.error}", status=status
                )
