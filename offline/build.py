"""A whole build: sweep, partition, validate, publish, with the job row kept up to date.

Publishing is the last step: the set's rows are written while its status is ``building``
(never served), then one transaction marks it ready and flips the hand's active pointer. An
exception, SIGTERM or SIGKILL at any earlier point leaves the served set untouched; the job
and the unfinished set end ``failed`` or ``cancelled`` (or, after SIGKILL, are marked failed
by the server's heartbeat check).
"""

from __future__ import annotations

import logging
import os
import signal
import time
from dataclasses import dataclass, field
from types import FrameType
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from offline.grid import GridSpec
from offline.partition import PartitionResult, partition
from offline.sweep import SweepResult, sweep
from offline.validate import grid_stats, off_grid_stats
from service.core import ik
from service.core.hand_model import load_hand
from service.core.quality import QualityParams
from service.core.search import SearchParams
from service.core.tables import GraspTable, RegionFit
from service.store import db, repository
from service.store.models import JobState, TableSetStatus

log = logging.getLogger("offline.build")
HEARTBEAT_SECONDS = 1.0  # the server declares a job dead after GRASP_JOB_STALE_SECONDS


class BuildCancelled(Exception):
    """The build was asked to stop (SIGTERM, or its job was cancelled)."""


class BuildRejected(Exception):
    """The table set failed validation, so it is not published."""


def check_publishable(stats: dict[str, Any], threshold: float) -> None:
    """DESIGN's bar for serving a set: fit error within the threshold at every sample, and a
    valid configuration from the surfaces at every feasible sample."""
    if stats["q_ratio_grid"].get("n", 0) == 0:
        raise BuildRejected("no feasible sample on this grid")
    if stats["max_fit_error"] > threshold:
        raise BuildRejected(
            f"fit error {stats['max_fit_error']:.3g} m exceeds the threshold {threshold:.3g} m"
        )
    if stats["n_invalid_from_surfaces"]:
        raise BuildRejected(
            f"{stats['n_invalid_from_surfaces']} feasible samples get no valid configuration "
            "from the surfaces"
        )


@dataclass(frozen=True)
class BuildParams:
    hand: str = "allegro_right"
    grid: GridSpec = field(default_factory=GridSpec)
    quality: QualityParams = field(default_factory=QualityParams)
    search: SearchParams = field(default_factory=SearchParams)
    threshold: float = 0.001  # m: the fit error allowed at every sample
    max_regions: int = 1000  # the partition stops cutting here (the set then fails the gate)
    height_margin: float = 0.0005  # m: extra free height asked of every sample (offline/sweep)
    limit_margin: float = 0.0  # rad: the search keeps this far inside every range (offline/sweep)
    workers: int | None = None
    off_grid_samples: int = 200

    def as_dict(self) -> dict[str, Any]:
        return {
            "hand": self.hand,
            "grid": self.grid.as_dict(),
            "grid_spec": self.grid.to_params(),
            "quality": self.quality.as_dict(),
            "search": self.search.as_dict(),
            "threshold": self.threshold,
            "max_regions": self.max_regions,
            "height_margin": self.height_margin,
            "limit_margin": self.limit_margin,
            "workers": self.workers,
            "off_grid_samples": self.off_grid_samples,
        }


def _on_sigterm(signum: int, frame: FrameType | None) -> None:
    raise BuildCancelled("stopped by SIGTERM")


def sample_columns(sw: SweepResult, part: PartitionResult) -> dict[str, Any]:
    n_h, n_w = sw.valid.shape
    i, j = np.meshgrid(np.arange(n_h), np.arange(n_w), indexing="ij")
    rows = sw.rows.reshape(-1, ik.ROW)
    return {
        "i": i.ravel(),
        "j": j.ravel(),
        "height": sw.heights.ravel(),
        "width": sw.widths.ravel(),
        "feasible": sw.valid.ravel(),
        "status": rows[:, ik.STATUS].astype(int),
        "region": np.where(part.region_of.ravel() >= 0, part.region_of.ravel(), np.nan),
        "ref_x": rows[:, ik.REF],
        "ref_y": rows[:, ik.REF + 1],
        "ref_z": rows[:, ik.REF + 2],
        "q": np.nan_to_num(rows[:, ik.QUAL]),
        "q_hand": np.nan_to_num(rows[:, ik.QUAL + 1]),
        "q_fingertips": np.nan_to_num(rows[:, ik.QUAL + 2]),
        "q_height": np.nan_to_num(rows[:, ik.QUAL + 3]),
        "allowed_height": rows[:, ik.HALLOW],
        "joints": rows[:, ik.Q0 : ik.Q0 + 16],
        "q_table": part.q_table.ravel(),
        "table_valid": np.where(sw.valid.ravel(), part.table_valid.ravel(), np.nan),
    }


def region_rows(grid: GridSpec, part: PartitionResult) -> list[dict[str, Any]]:
    h = grid.heights
    w = grid.widths
    out = []
    for r in part.regions:
        if r.coef is None:
            continue
        (i0, i1), (j0, j1) = r.rows, r.cols
        out.append(
            {
                "index": r.index,
                # half a grid step beyond the outer samples, so regions tile the plane
                "bounds": {
                    "height": [h[i0] - grid.height_step / 2, h[i1] + grid.height_step / 2],
                    "width": [w[j0] - grid.width_step / 2, w[j1] + grid.width_step / 2],
                    "rows": [i0, i1],
                    "cols": [j0, j1],
                    "part": r.part,
                },
                "coef_x": r.coef[:, 0],
                "coef_y": r.coef[:, 1],
                "coef_z": r.coef[:, 2],
                "max_error": dict(zip("xyz", r.max_error.tolist(), strict=True)),
                "rms_error": dict(zip("xyz", r.rms_error.tolist(), strict=True)),
                "n_samples": r.n_samples,
            }
        )
    return out


def domain_of(sw: SweepResult) -> dict[str, Any]:
    """The feasible samples: per width column, the runs [first, count] of feasible heights."""
    heights = sw.grid.heights
    lo: list[float | None] = []
    hi: list[float | None] = []
    runs: list[list[list[int]]] = []
    for j in range(sw.valid.shape[1]):
        col = sw.valid[:, j]
        rows = np.flatnonzero(col)
        lo.append(float(heights[rows[0]]) if rows.size else None)
        hi.append(float(heights[rows[-1]]) if rows.size else None)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], col.astype(int), [0]])))
        runs.append([[int(a), int(b - a)] for a, b in zip(edges[::2], edges[1::2], strict=True)])
    return {
        "heights": heights.tolist(),
        "widths": sw.grid.widths.tolist(),
        "height_lo": lo,
        "height_hi": hi,
        "runs": runs,
    }


class JobReporter:
    """Throttled heartbeats; raises BuildCancelled when the job was cancelled elsewhere."""

    def __init__(self, factory: sessionmaker[Session], job_id: str) -> None:
        self.factory = factory
        self.job_id = job_id
        self.last = 0.0

    def __call__(self, progress: float, message: str, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self.last < HEARTBEAT_SECONDS:
            return
        self.last = now
        with self.factory.begin() as session:
            state = repository.heartbeat(
                session, self.job_id, min(max(progress, 0.0), 1.0), message
            )
        if state != JobState.RUNNING:
            raise BuildCancelled(f"job is {state}")


def run_build(
    params: BuildParams, database_url: str, job_id: str | None = None
) -> tuple[int, dict[str, Any]]:
    """Build, validate and publish one table set; returns (version, summary)."""
    db.upgrade_to_head(database_url)
    factory = db.make_session_factory(db.make_engine(database_url))
    model = load_hand(params.hand)
    with factory.begin() as session:
        if job_id is None:
            job_id = repository.create_job(session, params.hand, params.as_dict()).id
        repository.update_job(session, job_id, state=JobState.RUNNING, pid=os.getpid())
        repository.upsert_hand(session, model.name, model.to_json())
        version = repository.create_table_set(
            session,
            params.hand,
            params.as_dict(),
            params.grid.heights,
            params.grid.widths,
            job_id=job_id,
        )
        repository.update_job(session, job_id, table_set_version=version)
    report = JobReporter(factory, job_id)
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        summary = _build_and_publish(params, factory, version, report, job_id)
        return version, summary
    except BaseException as exc:
        cancelled = isinstance(exc, BuildCancelled | KeyboardInterrupt)
        with factory.begin() as session:
            if repository.get_table_set(session, version).status == TableSetStatus.READY:
                raise  # published (and the job ended) in one transaction before the signal
            repository.fail_table_set(session, version, f"{type(exc).__name__}: {exc}")
            repository.update_job(
                session,
                job_id,
                state=JobState.CANCELLED if cancelled else JobState.FAILED,
                error=f"{type(exc).__name__}: {exc}",
            )
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)


def _build_and_publish(
    params: BuildParams,
    factory: sessionmaker[Session],
    version: int,
    report: JobReporter,
    job_id: str,
) -> dict[str, Any]:
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    report(0.0, "sweeping the grid", force=True)
    sw = sweep(
        params.grid,
        params.hand,
        params.quality,
        params.search,
        workers=params.workers,
        progress=lambda done, total: report(0.8 * done / total, f"swept {done}/{total} widths"),
        height_margin=params.height_margin,
        limit_margin=params.limit_margin,
    )
    timings["sweep_s"] = time.perf_counter() - t0
    t1 = time.perf_counter()
    report(0.8, "partitioning and fitting", force=True)
    part = partition(sw, params.hand, params.quality, params.threshold, params.max_regions)
    timings["partition_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    regions = region_rows(params.grid, part)
    domain = domain_of(sw)
    domain["part3_ceiling"] = [None if np.isnan(c) else float(c) for c in part.ceiling]
    stats = grid_stats(sw, part)
    stats["n_regions"] = len(regions)
    stats["evaluations"] = int(sw.evaluations.sum())
    fits = [
        RegionFit(
            index=r["index"],
            bounds=r["bounds"],
            coef_x=list(r["coef_x"]),
            coef_y=list(r["coef_y"]),
            coef_z=list(r["coef_z"]),
            max_error=r["max_error"],
            n_samples=r["n_samples"],
        )
        for r in regions
    ]
    table = GraspTable(
        version=version,
        hand=params.hand,
        grid=params.grid.as_dict(),
        regions=fits,
        domain=domain,
        quality=params.quality.as_dict(),
    )
    report(0.85, "validating off the grid", force=True)
    stats["q_ratio_off_grid"] = off_grid_stats(table, params.quality, params.off_grid_samples)
    timings["validate_s"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    report(0.9, "writing the table set", force=True)
    with factory.begin() as session:
        repository.insert_samples(session, version, sample_columns(sw, part))
        repository.insert_regions(session, version, regions)
    timings["write_s"] = time.perf_counter() - t3
    timings["total_s"] = time.perf_counter() - t0
    report(0.99, "publishing", force=True)
    description = {
        "method": "parts 2/3 by the part-3 ceiling, then k-d bisection",
        "threshold": params.threshold,
        "ceiling": "domain.part3_ceiling",
    }
    check_publishable(stats, params.threshold)
    with factory.begin() as session:  # ready, pointer flip and job end: one transaction
        repository.finish_table_set(session, version, stats, timings, domain, description)
        repository.activate(session, params.hand, version)
        repository.update_job(
            session, job_id, state=JobState.SUCCEEDED, progress=1.0, message="published"
        )
    log.info("published table set %s: %s", version, stats)
    return {"version": version, "stats": stats, "timings": timings}
