"""Build jobs: one build at a time, its progress, and detection of builds that died.

Why: a build runs as a separate process that the server cannot watch directly. The process
reports through its job row (state, progress, heartbeat); the server reads it. A process that
is killed stops heartbeating, and ``mark_stale_jobs_failed`` turns its job, and the table set
it was writing, into ``failed``, which frees the slot for the next build. Nothing here commits.

A job ends once: ``start_job`` moves it from queued to running and ``end_job`` from queued or
running to an end state, each by one conditional UPDATE, so whoever ends it first (the builder
publishing, an API cancel, the watchdog) decides its state and nobody overwrites it after.
"""

from __future__ import annotations

import math
import uuid
from collections.abc import Mapping
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import and_, or_, select, text, update
from sqlalchemy.orm import Session

from service.store import convert
from service.store.errors import JobAlreadyRunning, JobNotFound
from service.store.models import (
    ACTIVE_JOB_STATES,
    BuildJob,
    JobState,
    TableSet,
    TableSetStatus,
    utcnow,
)

_UPDATABLE = frozenset(
    (
        "state",
        "progress",
        "message",
        "pid",
        "heartbeat_at",
        "started_at",
        "finished_at",
        "error",
        "table_set_version",
        "params",
    )
)
_TERMINAL = frozenset((JobState.SUCCEEDED, JobState.FAILED, JobState.CANCELLED))


PROGRESS_DIGITS = 3  # a tenth of a percent: finer steps say nothing to a person watching


def _check_progress(progress: float) -> float:
    progress = float(progress)
    if not (math.isfinite(progress) and 0.0 <= progress <= 1.0):
        raise ValueError(f"progress must be in [0, 1], got {progress}")
    return round(progress, PROGRESS_DIGITS)


def create_job(
    session: Session, hand: str, params: Mapping[str, Any], *, job_id: str | None = None
) -> BuildJob:
    """A new ``queued`` job for ``hand``; ``JobAlreadyRunning`` while another is queued or
    running (run ``mark_stale_jobs_failed`` first to clear builds that died).

    The check and the insert are serialised across processes (replicas, several workers):
    the transaction first takes the database's write lock (SQLite) or an advisory lock
    (PostgreSQL), so two concurrent requests cannot both see "no build" and both insert.
    """
    lock_job_creation(session)
    busy = running_job(session)
    if busy is not None:
        raise JobAlreadyRunning(busy.id)
    job = BuildJob(
        id=job_id or uuid.uuid4().hex,
        hand=hand,
        state=JobState.QUEUED,
        params=convert.to_jsonable(params),
        progress=0.0,
    )
    session.add(job)
    session.flush()
    return job


JOB_LOCK_KEY = 0x6A6F6273  # any constant: names the advisory lock of job creation


def lock_job_creation(session: Session) -> None:
    """Serialise this transaction with every other that creates a job or imports a table set
    (until it ends)."""
    dialect = session.get_bind().dialect.name
    if dialect == "postgresql":
        session.execute(text("SELECT pg_advisory_xact_lock(:key)"), {"key": JOB_LOCK_KEY})
    elif dialect == "sqlite":
        # A write, even one that changes nothing, takes SQLite's write lock until commit;
        # another writer waits (busy_timeout) and then sees this transaction's job.
        session.execute(update(BuildJob).where(BuildJob.id == "").values(progress=0.0))


def get_job(session: Session, job_id: str) -> BuildJob:
    """The job ``job_id`` as the database has it now; ``JobNotFound`` if there is none."""
    job = session.get(BuildJob, job_id, populate_existing=True)
    if job is None:
        raise JobNotFound(job_id)
    return job


def update_job(session: Session, job_id: str, **fields: Any) -> BuildJob:
    """Set columns of a job (state, progress, message, pid, heartbeat_at, started_at,
    finished_at, error, table_set_version, params); the updated job.

    Entering ``running`` sets ``started_at`` and entering a final state (succeeded, failed,
    cancelled) sets ``finished_at``, unless they are given.
    """
    unknown = set(fields) - _UPDATABLE
    if unknown:
        raise ValueError(f"build jobs have no updatable fields {sorted(unknown)}")
    job = get_job(session, job_id)
    now = utcnow()
    if "state" in fields:
        state = JobState(fields["state"])  # ValueError for an unknown state
        fields["state"] = state.value
        if state == JobState.RUNNING:
            fields.setdefault("started_at", job.started_at or now)
        if state in _TERMINAL:
            fields.setdefault("finished_at", now)
    if "progress" in fields:
        fields["progress"] = _check_progress(fields["progress"])
    if "params" in fields:
        fields["params"] = convert.to_jsonable(fields["params"])
    for name, value in fields.items():
        setattr(job, name, value)
    session.flush()
    return job


def running_job(session: Session, hand: str | None = None) -> BuildJob | None:
    """The newest queued or running job (of ``hand``, if given), or None."""
    query = select(BuildJob).where(BuildJob.state.in_(ACTIVE_JOB_STATES))
    if hand is not None:
        query = query.where(BuildJob.hand == hand)
    query = query.order_by(BuildJob.created_at.desc()).limit(1)
    return session.scalars(query.execution_options(populate_existing=True)).first()


def _state(session: Session, job_id: str) -> str:
    state = session.scalar(select(BuildJob.state).where(BuildJob.id == job_id))
    if state is None:
        raise JobNotFound(job_id)
    return state


def start_job(session: Session, job_id: str, pid: int) -> str:
    """Move a ``queued`` job to ``running`` for the builder process ``pid``; the job's state
    now (anything but ``running`` means it ended before it started: the build must not run)."""
    now = utcnow()
    session.execute(
        update(BuildJob)
        .where(BuildJob.id == job_id, BuildJob.state == JobState.QUEUED.value)
        .values(state=JobState.RUNNING.value, pid=pid, started_at=now, heartbeat_at=now)
    )
    return _state(session, job_id)


def end_job(
    session: Session,
    job_id: str,
    state: JobState,
    *,
    error: str | None = None,
    message: str | None = None,
) -> bool:
    """End a queued or running job in ``state``; False (and nothing changed) if it had
    already ended. Succeeded sets progress 1."""
    if state not in _TERMINAL:
        raise ValueError(f"{state!r} is not an end state")
    values: dict[str, Any] = {"state": state.value, "finished_at": utcnow(), "error": error}
    if message is not None:
        values["message"] = message
    if state == JobState.SUCCEEDED:
        values["progress"] = 1.0
    result = session.execute(
        update(BuildJob)
        .where(BuildJob.id == job_id, BuildJob.state.in_(ACTIVE_JOB_STATES))
        .values(values)
        .execution_options(synchronize_session=False)
    )
    ended = bool(result.rowcount)  # type: ignore[attr-defined]
    if not ended:
        _state(session, job_id)  # JobNotFound for an unknown job
    return ended


def recent_jobs(session: Session, hand: str, limit: int = 1) -> list[BuildJob]:
    """The newest ``limit`` jobs of ``hand`` in any state, newest first."""
    query = (
        select(BuildJob)
        .where(BuildJob.hand == hand)
        .order_by(BuildJob.created_at.desc())
        .limit(limit)
        .execution_options(populate_existing=True)
    )
    return list(session.scalars(query))


def heartbeat(session: Session, job_id: str, progress: float, message: str | None = None) -> str:
    """Record that the build of ``job_id`` is alive at ``progress``; the job's state now.

    A build should stop when the state returned is no longer ``running`` (it was cancelled,
    or declared dead by ``mark_stale_jobs_failed``); an ended job is left as it is.
    ``message=None`` keeps the old message.
    """
    values: dict[str, Any] = {"heartbeat_at": utcnow(), "progress": _check_progress(progress)}
    if message is not None:
        values["message"] = message
    session.execute(
        update(BuildJob)
        .where(BuildJob.id == job_id, BuildJob.state == JobState.RUNNING.value)
        .values(values)
    )
    return _state(session, job_id)


def mark_stale_jobs_failed(
    session: Session, older_than: timedelta, *, now: datetime | None = None
) -> list[str]:
    """Fail queued or running jobs silent for longer than ``older_than``; their ids.

    Silent: the last heartbeat is older than the cutoff, or there was none and the job was
    created before it. The ``building`` table sets of those jobs are failed too.
    """
    now = utcnow() if now is None else now
    cutoff = now - older_than
    silent = or_(
        BuildJob.heartbeat_at < cutoff,
        and_(BuildJob.heartbeat_at.is_(None), BuildJob.created_at < cutoff),
    )
    stale = session.execute(
        select(BuildJob.id, BuildJob.table_set_version).where(
            BuildJob.state.in_(ACTIVE_JOB_STATES), silent
        )
    ).all()
    if not stale:
        return []
    ids = [row.id for row in stale]
    error = f"no heartbeat for more than {older_than} (last check {now.isoformat()})"
    session.execute(
        update(BuildJob)
        .where(BuildJob.id.in_(ids))
        .values(state=JobState.FAILED.value, finished_at=now, error=error)
    )
    versions = [row.table_set_version for row in stale if row.table_set_version is not None]
    session.execute(
        update(TableSet)
        .where(
            or_(TableSet.version.in_(versions), TableSet.job_id.in_(ids)),
            TableSet.status == TableSetStatus.BUILDING.value,
        )
        .values(status=TableSetStatus.FAILED.value, finished_at=now, error=f"build job: {error}")
    )
    return ids
