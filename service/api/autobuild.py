"""The default hand's build while nothing is served: when to start it, and why it is not ready.

Why: a first start on an empty store must become ready without a person. The server starts the
default build at start-up and, should it fail, starts it again with a bounded exponential
backoff (``GRASP_BUILD_RETRY_SECONDS`` doubling up to ``GRASP_BUILD_RETRY_MAX_SECONDS``, at most
``GRASP_BUILD_RETRY_LIMIT`` retries). The schedule is computed from the store's jobs alone, so
every worker and replica agrees on it, and job creation's lock lets exactly one of them start
the build. A cancelled build is not retried: a person (or a stopping server) chose to stop it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, timedelta
from typing import Any

from service.api.schemas import BuildBrief
from service.settings import Settings
from service.store.models import ACTIVE_JOB_STATES, BuildJob, JobState


@dataclass(frozen=True)
class BuildOutlook:
    """The default hand's newest build and what the server will do about it."""

    latest: dict[str, Any] | None  # the newest job, as GET /admin/jobs shows it in brief
    failures: int  # consecutive failed jobs, newest first
    retry_at: datetime | None  # when the next attempt starts; None: none is planned

    def retry_in(self, now: datetime) -> float | None:
        if self.retry_at is None:
            return None
        return max(round((self.retry_at - now).total_seconds(), 1), 0.0)


def job_brief(job: BuildJob) -> dict[str, Any]:
    return {name: getattr(job, name) for name in BuildBrief.model_fields}


def history(settings: Settings) -> int:
    """How many recent jobs the schedule reads: enough to tell the limit was passed."""
    return settings.build_retry_limit + 2


def retry_delay(settings: Settings, failures: int) -> float:
    """Seconds to wait after the ``failures``-th consecutive failure (1, 2, ...)."""
    doubled = settings.build_retry_seconds * 2.0 ** max(failures - 1, 0)
    return float(min(doubled, settings.build_retry_max_seconds))


def outlook(settings: Settings, jobs: Sequence[BuildJob]) -> BuildOutlook:
    """What to do for the default hand given its jobs, newest first."""
    if not jobs:
        return BuildOutlook(None, 0, None)
    latest = jobs[0]
    failures = 0
    for job in jobs:
        if job.state != JobState.FAILED:
            break
        failures += 1
    retry_at = None
    if (
        settings.build_on_start
        and latest.state == JobState.FAILED
        and failures <= settings.build_retry_limit
        and latest.finished_at is not None
    ):
        retry_at = latest.finished_at + timedelta(seconds=retry_delay(settings, failures))
    return BuildOutlook(job_brief(latest), failures, retry_at)


def why_not_served(
    hand: str, view: BuildOutlook, settings: Settings, now: datetime, refused: str | None
) -> str:
    """A sentence for the 503 answers: why ``hand`` has no table set and what happens next."""
    head = f"no table set is active for hand {hand!r}"
    if refused:
        head += f" ({refused})"
    start = f"start one with POST /admin/rebuild or `python -m offline build --hand {hand}`"
    job = view.latest
    if job is None:
        return f"{head}: no build has run yet; {start}"
    if job["state"] in ACTIVE_JOB_STATES:
        step = f": {job['message']}" if job["message"] else ""
        return (
            f"{head}: a build is running (job {job['id']} {job['state']}, "
            f"{job['progress']:.0%} done{step})"
        )
    if job["state"] == JobState.FAILED:
        what = f"{head}: the last build (job {job['id']}) failed: {job['error']}"
        wait = view.retry_in(now)
        if wait is not None:
            attempt = view.failures + 1
            return (
                f"{what}; it is retried in {wait:.0f} s "
                f"(attempt {attempt} of {settings.build_retry_limit + 1})"
            )
        if settings.build_on_start and view.failures > settings.build_retry_limit:
            return (
                f"{what}; {view.failures} builds failed in a row, so no more are retried; {start}"
            )
        return f"{what}; {start}"
    if job["state"] == JobState.CANCELLED:
        return f"{head}: the last build (job {job['id']}) was cancelled ({job['error']}); {start}"
    return (
        f"{head}: the last build (job {job['id']}) succeeded without activating its set; "
        "activate it with POST /admin/tables/{version}/activate or " + start
    )
