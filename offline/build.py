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
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from sqlalchemy.orm import Session, sessionmaker

from offline.grid import GridSpec
from offline.heartbeat import BuildCancelled, Heartbeat
from offline.partition import PartitionResult, partition
from offline.physics import PhysicsParams
from offline.physics_build import check_table_physics
from offline.progress import ProgressLog
from offline.sweep import SweepResult, sweep
from offline.validate import grid_stats, off_grid_stats
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.search.optimal import SearchParams
from service.core.solve import layout
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import GraspTable, RegionFit
from service.core.warmup import warm_kernels
from service.store import db, repository
from service.store.models import JobState, TableSetStatus

log = logging.getLogger("offline.build")
KERNEL_SHARE = 0.02  # of the job's progress: loading the kernels (compiling, on a cold cache)
SWEEP_SHARE = 0.8  # of the job's progress, up to the end of the sweep: it dominates a build
__all__ = ["BuildCancelled", "BuildParams", "BuildRejected", "run_build"]


class BuildRejected(Exception):
    """The table set failed validation, so it is not published."""


def check_physics(physics: dict[str, Any] | None, min_held: float) -> None:
    """The physics gate: enough of the checked grasps held in all six directions."""
    if physics is None or physics["n"] == 0:
        return  # nothing to check (physics_samples 0): said in the summary, not a failure
    if physics["ok_fraction"] < min_held:
        first = physics["failures"][0] if physics["failures"] else {}
        raise BuildRejected(
            f"{physics['ok']} of {physics['n']} checked grasps held in all six directions and "
            f"passed the static checks ({100 * physics['ok_fraction']:.1f}% < "
            f"{100 * min_held:.1f}%); the first failure: {first.get('reason')} at height "
            f"{first.get('height')} m, width {first.get('width')} m"
        )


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
    grasp_type: str = DEFAULT_GRASP_TYPE  # service.core.hand.roles.GRASP_TYPES
    grid: GridSpec = field(default_factory=GridSpec)
    quality: QualityParams = field(default_factory=QualityParams)
    search: SearchParams = field(default_factory=SearchParams)
    threshold: float = 0.001  # m: the fit error allowed at every sample
    max_regions: int = 1000  # the partition stops cutting here (the set then fails the gate)
    height_margin: float = 0.0005  # m: extra free height asked of every sample (offline/sweep)
    limit_margin: float = 0.0  # rad: the search keeps this far inside every range (offline/sweep)
    workers: int | None = None
    off_grid_samples: int = 200
    physics: PhysicsParams = field(default_factory=PhysicsParams)
    physics_samples: int = 400  # grasps checked in MuJoCo, at least one per region
    min_held_fraction: float = 0.9  # the publish gate: checked grasps held in all 6 directions

    def as_dict(self) -> dict[str, Any]:
        return {
            "hand": self.hand,
            "grasp_type": self.grasp_type,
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
            "physics": self.physics.as_dict(),
            "physics_samples": self.physics_samples,
            "min_held_fraction": self.min_held_fraction,
        }


def sample_columns(sw: SweepResult, part: PartitionResult) -> dict[str, Any]:
    n_h, n_w = sw.valid.shape
    i, j = np.meshgrid(np.arange(n_h), np.arange(n_w), indexing="ij")
    rows = sw.rows.reshape(-1, sw.rows.shape[-1])
    ref, quality = layout.REFERENCE.of_rows(rows), layout.QUALITY.of_rows(rows)
    return {
        "i": i.ravel(),
        "j": j.ravel(),
        "height": sw.heights.ravel(),
        "width": sw.widths.ravel(),
        "feasible": sw.valid.ravel(),
        "status": rows[:, layout.STATUS].astype(int),
        "region": np.where(part.region_of.ravel() >= 0, part.region_of.ravel(), np.nan),
        "ref_x": ref[:, 0],
        "ref_y": ref[:, 1],
        "ref_z": ref[:, 2],
        "q": np.nan_to_num(quality[:, 0]),
        "q_hand": np.nan_to_num(quality[:, 1]),
        "q_fingertips": np.nan_to_num(quality[:, 2]),
        "q_height": np.nan_to_num(quality[:, 3]),
        "allowed_height": rows[:, layout.HALLOW],
        "joints": rows[:, layout.Q0 :],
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


def run_build(
    params: BuildParams, database_url: str, job_id: str | None = None, activate: bool = True
) -> tuple[int, dict[str, Any]]:
    """Build, validate and publish one table set (and serve it, with ``activate``); returns
    (version, summary). ``job_id`` is a queued job to run as (default: a new job).

    ``BuildCancelled`` when the job was ended before or during the build (its state is then
    left as whoever ended it set it), ``BuildRejected`` when the set fails the publish gate.
    """
    db.upgrade_to_head(database_url)
    factory = db.make_session_factory(db.make_engine(database_url))
    with factory.begin() as session:
        model = repository.load_stored_hand(session, params.hand)
    model.grasp_type(params.grasp_type)  # ValueError: the hand does not do it
    model_json = model.to_json()
    with factory.begin() as session:
        if job_id is None:
            job_id = repository.create_job(session, params.hand, params.as_dict()).id
        state = repository.start_job(session, job_id, os.getpid())
    if state != JobState.RUNNING:
        raise BuildCancelled(f"job {job_id} is {state}; the build does not start")
    with Heartbeat(factory, job_id, progress_log=ProgressLog(job_id)) as beat:
        with factory.begin() as session:
            version = repository.create_table_set(
                session,
                params.hand,
                params.as_dict(),
                params.grid.heights,
                params.grid.widths,
                job_id=job_id,
                hand_model=model_json,
            )
            repository.update_job(session, job_id, table_set_version=version)
        try:
            summary = _build_and_publish(params, model, factory, version, beat, job_id, activate)
        except BaseException as exc:
            beat.stop()  # before the job is ended here: no beat may take that for a cancel
            instead = _abandon(factory, job_id, version, exc)
            if instead is exc:
                raise
            raise instead from exc
    return version, summary


def _abandon(
    factory: sessionmaker[Session], job_id: str, version: int, exc: BaseException
) -> BaseException:
    """End the job and its set after ``exc``, unless the job had ended already; what to raise
    (``BuildCancelled`` when the job was ended elsewhere: its state and reason stay)."""
    cancelled = isinstance(exc, BuildCancelled | KeyboardInterrupt)
    reason = f"{type(exc).__name__}: {exc}"
    with factory.begin() as session:
        if repository.get_table_set(session, version).status == TableSetStatus.READY:
            return exc  # published (and the job ended) in one transaction before the stop
        state = JobState.CANCELLED if cancelled else JobState.FAILED
        ended_here = repository.end_job(session, job_id, state, error=reason)
        job = repository.get_job(session, job_id)
        status = (
            TableSetStatus.CANCELLED if job.state == JobState.CANCELLED else TableSetStatus.FAILED
        )
        why = reason if ended_here else f"build {job.state}: {job.error}"
        repository.fail_table_set(session, version, why, status=status)
    if ended_here:
        return exc
    return BuildCancelled(f"job {job_id} was {job.state} elsewhere: {job.error}")


def _build_and_publish(
    params: BuildParams,
    model: HandModel,
    factory: sessionmaker[Session],
    version: int,
    beat: Heartbeat,
    job_id: str,
    activate: bool,
) -> dict[str, Any]:
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    beat(0.0, "loading the compiled kernels")
    timings["kernels_s"] = warm_kernels(
        model, on_step=lambda p: beat(KERNEL_SHARE * p.done / p.total, p.describe(),
                                      milestone=False),
    )  # fmt: skip
    beat(KERNEL_SHARE, "sweeping the grid")
    sw = sweep(
        params.grid,
        model,
        params.quality,
        params.search,
        workers=params.workers,
        progress=lambda fraction, phase: beat(
            KERNEL_SHARE + (SWEEP_SHARE - KERNEL_SHARE) * fraction, phase, milestone=False
        ),
        height_margin=params.height_margin,
        limit_margin=params.limit_margin,
        kind=params.grasp_type,
    )
    timings["sweep_s"] = time.perf_counter() - t0 - timings["kernels_s"]
    t1 = time.perf_counter()
    beat(SWEEP_SHARE, "partitioning and fitting")
    arrays = arrays_for_model(model, params.grasp_type)
    part = partition(sw, arrays, params.quality, params.threshold, params.max_regions)
    timings["partition_s"] = time.perf_counter() - t1
    t2 = time.perf_counter()
    regions = region_rows(params.grid, part)
    domain = domain_of(sw)
    domain["part3_ceiling"] = [None if np.isnan(c) else float(c) for c in part.ceiling]
    stats = grid_stats(sw, part)
    stats["n_regions"] = len(regions)
    stats["evaluations"] = int(sw.evaluations.sum())
    table = GraspTable(
        version=version,
        model=model,
        grid=params.grid.as_dict(),
        regions=[region_fit(r) for r in regions],
        domain=domain,
        quality=params.quality.as_dict(),
        grasp_type=params.grasp_type,
    )
    beat(0.85, "validating off the grid")
    stats["q_ratio_off_grid"] = off_grid_stats(table, params.quality, params.off_grid_samples)
    timings["validate_s"] = time.perf_counter() - t2
    t3 = time.perf_counter()
    beat(0.86, "writing the table set")
    with factory.begin() as session:
        repository.insert_samples(session, version, sample_columns(sw, part))
        repository.insert_regions(session, version, regions)
    timings["write_s"] = time.perf_counter() - t3
    # The accuracy gate before the physics (a set that fails it keeps its samples, to see why):
    # the physics checks the table's answers, which need sound surfaces.
    check_publishable(stats, params.threshold)
    t_physics = time.perf_counter()
    beat(0.87, "checking grasps in MuJoCo")
    checks, physics = check_table_physics(
        table,
        sw.valid,
        part.region_of,
        params.grid,
        params.physics,
        params.physics_samples,
        workers=params.workers,
        progress=lambda fraction: beat(0.87 + 0.12 * fraction, "checking grasps in MuJoCo",
                                       milestone=False),
    )  # fmt: skip
    if physics is not None:
        stats["physics_held_fraction"] = physics["held_fraction"]
        stats["physics_ok_fraction"] = physics["ok_fraction"]
    with factory.begin() as session:
        repository.insert_physics_checks(session, version, checks, physics)
    timings["physics_s"] = time.perf_counter() - t_physics
    timings["total_s"] = time.perf_counter() - t0
    beat(0.99, "publishing")
    description = {
        "method": "parts 2/3 by the part-3 ceiling, then k-d bisection",
        "threshold": params.threshold,
        "ceiling": "domain.part3_ceiling",
    }
    check_physics(physics, params.min_held_fraction)
    done = f"published table set {version}" + ("" if activate else " (not activated)")
    beat.stop()  # the job ends below; a cancel from now on is refused by end_job, not signalled
    # Ready, pointer flip and job end in one transaction. The job ends first, and only if it
    # is still running: a cancel or the watchdog that came first wins and nothing is published.
    with factory.begin() as session:
        if not repository.end_job(session, job_id, JobState.SUCCEEDED, message=done):
            raise BuildCancelled(f"job {job_id} ended before table set {version} was published")
        repository.finish_table_set(session, version, stats, timings, domain, description)
        if activate:
            repository.activate(session, params.hand, version)
    summary = {"version": version, "stats": stats, "timings": timings, "activated": activate}
    log.info(f"{done}: {summary_text(summary)}", extra={"job": job_id, **summary})
    return summary


def summary_text(summary: dict[str, Any]) -> str:
    """A build's summary in a few words, for its log line."""
    stats = summary["stats"]
    off_grid = stats.get("q_ratio_off_grid", {})
    return (
        f"{stats['q_ratio_grid'].get('n', 0)} feasible samples, {stats['n_regions']} regions, "
        f"max fit error {stats['max_fit_error']:.2g} m, "
        f"off-grid median Q ratio {off_grid.get('median', float('nan')):.3f}, "
        f"held in MuJoCo {_held_text(stats)}, "
        f"{summary['timings']['total_s']:.1f} s"
    )


def _held_text(stats: dict[str, Any]) -> str:
    fraction = stats.get("physics_held_fraction")
    return "not checked" if fraction is None else f"{100 * fraction:.1f}%"


def region_fit(row: dict[str, Any]) -> RegionFit:
    """The core's view of one stored region row."""
    return RegionFit(
        index=row["index"],
        bounds=row["bounds"],
        coef_x=list(row["coef_x"]),
        coef_y=list(row["coef_y"]),
        coef_z=list(row["coef_z"]),
        max_error=row["max_error"],
        n_samples=row["n_samples"],
    )
