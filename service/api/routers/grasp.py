"""``POST /grasp`` and ``POST /grasp/batch``.

The table route is ``async``: its work is ~35 µs of compiled solver and dictionary building,
less than the framework's own per-request cost, and a hop to the threadpool would cost more
than the work itself (it halves throughput). Most table queries never reach this route:
:mod:`service.api.fastlane` answers them with the same functions before FastAPI's machinery.
The optimal search (~10 ms) and batches (up to ``GRASP_BATCH_LIMIT`` objects) run in the
threadpool.
"""

from __future__ import annotations

from typing import Any

import pydantic_core
from fastapi import APIRouter, Request
from fastapi.concurrency import run_in_threadpool
from pydantic import ValidationError
from starlette.responses import Response

from service.api.errors import ApiError, error_responses, item_error
from service.api.query import (
    grasp_batch,
    grasp_optimal,
    hand_context,
    pose_of,
    resolve_hand,
    table_query,
)
from service.api.schemas import GraspAnswer, GraspBatchRequest, GraspBatchResponse, GraspRequest
from service.api.state import AppState
from service.core.quality import QualityParams

router = APIRouter(tags=["grasp"])


def _json(content: Any) -> Response:
    return Response(
        pydantic_core.to_json(content, inf_nan_mode="null"), media_type="application/json"
    )


@router.post(
    "/grasp",
    response_model=GraspAnswer,
    responses=error_responses(400, 422, 503),
    summary="Grasp configuration for one object",
)
async def grasp(body: GraspRequest, request: Request) -> Response:
    state: AppState = request.app.state.grasp
    if body.method == "optimal":
        state.require_kernels()
        hand = resolve_hand(body.hand, state.settings.default_hand)
        served = state.served(hand)
        quality = served.quality if served is not None else QualityParams()
        answer = await run_in_threadpool(
            grasp_optimal, hand_context(hand), served, body.height, body.width, pose_of(body),
            quality,
        )  # fmt: skip
    else:
        answer = table_query(state, body)  # see service.api.fastlane for the usual path
    return _json(answer)


def _validate_item(raw: Any) -> GraspRequest:
    try:
        return GraspRequest.model_validate(raw)
    except ValidationError as exc:
        body = item_error(exc.errors())
        raise ApiError(422, body["error"], body["message"], body["field"]) from None


@router.post(
    "/grasp/batch",
    response_model=GraspBatchResponse,
    responses=error_responses(400, 413, 422),
    summary="Grasp configurations for many objects, one result or error per item",
)
async def grasp_many(body: GraspBatchRequest, request: Request) -> Response:
    state: AppState = request.app.state.grasp
    state.require_kernels()
    limit = state.settings.batch_limit
    if len(body.items) > limit:
        raise ApiError(
            413,
            "too_many_items",
            f"a batch holds at most {limit} items (GRASP_BATCH_LIMIT), got {len(body.items)}",
            "items",
        )
    results = await run_in_threadpool(
        grasp_batch,
        body.items,
        default_hand=state.settings.default_hand,
        served_for=state.served,
        no_table=state.no_table,
        validate=_validate_item,
    )
    succeeded = sum(1 for r in results if r["status"] == 200)
    return _json({"count": len(results), "succeeded": succeeded, "results": results})
