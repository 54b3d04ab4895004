"""Admin endpoints (bearer token ``GRASP_ADMIN_TOKEN``): rebuild, jobs, cancel, activate."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path
from fastapi.concurrency import run_in_threadpool

from service.api.deps import AdminDep, SessionDep, StateDep
from service.api.errors import ApiError, error_responses
from service.api.query import resolve_hand
from service.api.routers.tables import Version
from service.api.schemas import MAX_GRID_SAMPLES, ActivateResponse, JobOut, RebuildRequest
from service.store import repository
from service.store.models import BuildJob

router = APIRouter(
    prefix="/admin",
    tags=["admin"],
    dependencies=[AdminDep],
    responses=error_responses(401, 403),
)

JobId = Annotated[str, Path(min_length=1, max_length=64)]


def job_out(job: BuildJob) -> dict[str, Any]:
    return {name: getattr(job, name) for name in JobOut.model_fields}


def _check_bounds(body: RebuildRequest) -> None:
    for axis in ("height", "width"):
        lo, hi = getattr(body, f"{axis}_min"), getattr(body, f"{axis}_max")
        if lo is not None and hi is not None and not lo < hi:
            raise ApiError(
                422, "invalid_value", f"{axis}_min ({lo} m) must be below {axis}_max ({hi} m)",
                f"{axis}_min",
            )  # fmt: skip
    # The builder's defaults where a value is omitted: heights and widths 1..200 mm, 1 mm.
    step = body.resolution or 0.001
    steps = (
        ((body.height_max or 0.2) - (body.height_min or 0.001)) / step,
        ((body.width_max or 0.2) - (body.width_min or 0.001)) / step,
    )  # floats, infinite for a step tiny enough (1e-320 m): compared before int() takes them
    if all(n < MAX_GRID_SAMPLES for n in steps):
        samples = (int(steps[0]) + 1) * (int(steps[1]) + 1)
        if samples <= MAX_GRID_SAMPLES:
            return
        grid = f"{samples:,}"
    else:
        grid = f"more than {MAX_GRID_SAMPLES:,}"
    raise ApiError(
        422, "invalid_value",
        f"resolution {step} m makes a grid of {grid} samples; at most "
        f"{MAX_GRID_SAMPLES:,} (25 times the paper's 40,000)", "resolution",
    )  # fmt: skip


@router.post(
    "/rebuild",
    status_code=202,
    response_model=JobOut,
    responses=error_responses(400, 409, 422),
    summary="Start a build in a separate process; 409 while one is queued or running",
)
def rebuild(state: StateDep, body: RebuildRequest | None = None) -> dict[str, Any]:
    body = body or RebuildRequest()
    hand = resolve_hand(body.hand, state.settings.default_hand)
    if state.hands.get(hand) is None:
        with state.factory() as session:  # a hand imported since the last poll
            state.hands.refresh(session)
        state.known_hand(hand)  # 422 unknown_hand if the store has none of that name
    model = state.known_hand(hand).model
    if body.grasp_type is not None and body.grasp_type not in model.grasp_type_names:
        raise ApiError(
            422, "invalid_value",
            f"hand {hand!r} does not do the {body.grasp_type} grasp (its mapping file's "
            f"grasp_types): its types are {', '.join(model.grasp_type_names)}", "grasp_type",
        )  # fmt: skip
    _check_bounds(body)
    overrides = body.model_dump(exclude={"hand", "activate"}, exclude_none=True)
    return job_out(state.runner.start(hand, overrides, activate=body.activate))


@router.get("/jobs/{job_id}", response_model=JobOut, responses=error_responses(404, 422))
def get_job(job_id: JobId, state: StateDep, session: SessionDep) -> dict[str, Any]:
    state.runner.reap()  # a job whose process just died reads as failed at once
    return job_out(repository.get_job(session, job_id))


@router.post(
    "/jobs/{job_id}/cancel",
    status_code=202,
    response_model=JobOut,
    responses=error_responses(404, 409, 422),
    summary="SIGTERM the build, SIGKILL after a grace period; the job ends cancelled",
)
def cancel_job(job_id: JobId, state: StateDep) -> dict[str, Any]:
    try:
        return job_out(state.runner.cancel(job_id))
    except ValueError as exc:
        raise ApiError(409, "conflict", str(exc)) from None


@router.post(
    "/tables/{version}/activate",
    response_model=ActivateResponse,
    responses=error_responses(404, 409, 422),
    summary="Serve an earlier (or any ready) table set: rollback",
)
async def activate(version: Version, state: StateDep) -> dict[str, Any]:
    def flip() -> dict[str, Any]:
        with state.factory.begin() as session:
            table_set = repository.get_table_set(session, version)
            hand = table_set.hand
            # Served only with the stored model: a set built with another one is refused.
            model = repository.get_hand(session, hand).model_json
            previous = repository.activate(session, hand, version, hand_model=model)
        state.tables.refresh()  # serve it before answering, not at the next poll
        return {"hand": hand, "version": version, "previous_version": previous}

    return await run_in_threadpool(flip)
