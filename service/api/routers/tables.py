"""Read endpoints for table sets, their regions (with coefficients) and samples (paged)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path, Query, Request
from starlette.responses import Response

from service.api.deps import SessionDep, StateDep
from service.api.errors import ApiError, error_responses
from service.api.schemas import RegionOut, SamplePage, TableSetDetail, TableSetSummary
from service.api.table_map import map_response
from service.api.view_schemas import TableMap
from service.store import repository
from service.store.models import Sample, TableSet

router = APIRouter(prefix="/tables", tags=["tables"])

# Versions and offsets are bound to what every SQL backend stores as an integer.
MAX_INT = 2**31 - 1
Version = Annotated[int, Path(ge=1, le=MAX_INT, description="table set version")]


def summary(table_set: TableSet, active: bool) -> dict[str, Any]:
    grid = table_set.params.get("grid") if isinstance(table_set.params, dict) else None
    return {
        "version": table_set.version,
        "hand": table_set.hand,
        "grasp_type": table_set.grasp_type,
        "status": table_set.status,
        "active": active,
        "created_at": table_set.created_at,
        "finished_at": table_set.finished_at,
        "n_samples": table_set.n_samples,
        "n_feasible": table_set.n_feasible,
        "n_regions": table_set.n_regions,
        "job_id": table_set.job_id,
        "grid": grid if isinstance(grid, dict) else None,
    }


def _is_active(session: SessionDep, table_set: TableSet) -> bool:
    active = repository.active_version(session, table_set.hand, table_set.grasp_type)
    return active == table_set.version


@router.get("", response_model=list[TableSetSummary], responses=error_responses(422))
def list_tables(
    session: SessionDep,
    hand: Annotated[str | None, Query(max_length=64, description="only this hand's")] = None,
) -> list[dict[str, Any]]:
    sets = repository.list_table_sets(session, hand)
    active = {h: repository.active_versions(session, h) for h in {s.hand for s in sets}}
    return [summary(s, active[s.hand].get(s.grasp_type) == s.version) for s in sets]


@router.get("/{version}", response_model=TableSetDetail, responses=error_responses(404, 422))
def get_table(version: Version, session: SessionDep) -> dict[str, Any]:
    table_set = repository.get_table_set(session, version)
    return {
        **summary(table_set, _is_active(session, table_set)),
        "hand_sha256": table_set.hand_sha256,
        "params": table_set.params,
        "stats": table_set.stats,
        "timings": table_set.timings,
        "domain": table_set.domain,
        "partition": table_set.partition,
        "physics": table_set.physics,
        "error": table_set.error,
    }


@router.get(
    "/{version}/regions", response_model=list[RegionOut], responses=error_responses(404, 422)
)
def get_regions(version: Version, session: SessionDep) -> list[dict[str, Any]]:
    repository.get_table_set(session, version)
    return [
        {
            "index": r.index,
            "bounds": r.bounds,
            "coef_x": r.coef_x,
            "coef_y": r.coef_y,
            "coef_z": r.coef_z,
            "max_error": r.max_error,
            "rms_error": r.rms_error,
            "n_samples": r.n_samples,
        }
        for r in repository.load_regions(session, version)
    ]


def _sample(s: Sample) -> dict[str, Any]:
    ref = [s.ref_x, s.ref_y, s.ref_z]
    return {
        "i": s.i,
        "j": s.j,
        "height": s.height,
        "width": s.width,
        "feasible": s.feasible,
        "status": s.status,
        "region": s.region,
        "reference_point": None if all(v is None for v in ref) else ref,
        "q": s.q,
        "q_hand": s.q_hand,
        "q_fingertips": s.q_fingertips,
        "q_height": s.q_height,
        "allowed_height": s.allowed_height,
        "joints": s.joints,
        "q_table": s.q_table,
        "table_valid": s.table_valid,
    }


@router.get(
    "/{version}/samples",
    response_model=SamplePage,
    responses=error_responses(404, 422),
    description="Samples ordered by (i, j): height index, then width index.",
)
def get_samples(
    version: Version,
    session: SessionDep,
    state: StateDep,
    offset: Annotated[int, Query(ge=0, le=MAX_INT)] = 0,
    limit: Annotated[int, Query(ge=1, le=MAX_INT, description="capped by the server")] = 100,
) -> dict[str, Any]:
    cap = state.settings.samples_page_limit
    if limit > cap:
        raise ApiError(422, "invalid_value", f"limit must be at most {cap}, got {limit}", "limit")
    table_set = repository.get_table_set(session, version)
    total = repository.count_samples(session, version)
    rows = repository.load_samples(session, version, offset=offset, limit=limit)
    return {
        "version": table_set.version,
        "offset": offset,
        "limit": limit,
        "total": total,
        "items": [_sample(s) for s in rows],
    }


@router.get("/{version}/map", response_model=TableMap, responses=error_responses(404, 422))
def get_map(version: Version, session: SessionDep, request: Request) -> Response:
    """Every sample on the [height, width] grid, with the build's physics checks: what the
    viewer's map draws (regions as the paper's Fig. 8, Q as its Fig. 9). Gzipped when the
    client accepts it (a 1 mm grid's JSON compresses well)."""
    table_set = repository.get_table_set(session, version)
    gzipped = "gzip" in request.headers.get("accept-encoding", "").lower()
    return map_response(session, table_set, gzipped)
