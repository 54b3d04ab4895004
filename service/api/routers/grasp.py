"""``POST /grasp`` and ``POST /grasp/batch``.

Both read their raw body and validate it with pydantic's JSON parser (``model_validate_json``):
FastAPI's own body handling (``json.loads``, then validation of the Python objects) costs
about as much as a whole table query. OpenAPI documents the same models (``openapi_extra``).
A table query (one compiled call, with the short climb where its row just misses validity:
``bench/bench_table_query.py``) is answered on the event loop; the full search where the climb
is not enough (longer: docs/performance.md) runs on a worker thread of the shared pool
(``AppState.run_search``), an optimal search and every batch on the heavy requests' threads
(``AppState.run_heavy``, :mod:`service.api.state`); their kernels release the GIL. A batch
answer is written piece by piece.
"""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from functools import partial

from fastapi import APIRouter, Request
from starlette.responses import Response, StreamingResponse

from service.api.batch import answer_batch
from service.api.body import json_response, read_body
from service.api.deps import StateDep
from service.api.errors import error_responses
from service.api.examples import request_body
from service.api.metrics import QUERY_METHOD
from service.api.query import (
    execution_of,
    grasp_optimal,
    pose_of,
    resolve_hand,
    searched,
    table_query,
)
from service.api.schemas import GraspAnswer, GraspBatchRequest, GraspBatchResponse, GraspRequest
from service.core.grasp import Deferred
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.solve.quality import QualityParams

router = APIRouter(tags=["grasp"])


def _pieces(chunks: list[bytes]) -> Response:
    """A JSON answer written piece by piece (``batch.batch_chunks``): the loop answers other
    requests between the pieces of a large one."""

    async def each() -> AsyncIterator[bytes]:
        for chunk in chunks:
            yield chunk
            await asyncio.sleep(0)  # let the loop answer others even where the socket keeps up

    length = str(sum(len(chunk) for chunk in chunks))
    return StreamingResponse(
        each(), media_type="application/json", headers={"content-length": length}
    )


@router.post(
    "/grasp",
    response_model=GraspAnswer,
    responses=error_responses(400, 422, 503),
    summary="Grasp configuration for one object",
    openapi_extra=request_body(GraspRequest),
)
async def grasp(request: Request, state: StateDep) -> Response:
    body = await read_body(request, GraspRequest)
    request.scope[QUERY_METHOD] = body.method
    if body.method == "optimal":
        state.require_kernels()
        hand = resolve_hand(body.hand, state.settings.default_hand)
        kind = body.grasp_type or DEFAULT_GRASP_TYPE
        served = state.served(hand, kind)
        quality = served.quality if served is not None else QualityParams()
        model, pose = state.known_hand(hand).model, pose_of(body)
        execution = execution_of(body, model)
        answer = await state.run_heavy(
            lambda: grasp_optimal(
                model, served, body.height, body.width, pose, quality, execution, kind
            )
        )
    else:
        result = table_query(state, body)
        if isinstance(result, Deferred):
            answer = await state.run_search(lambda: searched(result))
        else:
            answer = result
    return json_response(answer)


@router.post(
    "/grasp/batch",
    response_model=GraspBatchResponse,
    responses=error_responses(400, 413, 422, 503),
    summary="Grasp configurations for many objects, one result or error per item",
    openapi_extra=request_body(GraspBatchRequest),
)
async def grasp_many(request: Request, state: StateDep) -> Response:
    body = await request.body()
    content_type = request.headers.get("content-type")
    settings = state.settings
    work = partial(
        answer_batch,
        body,
        content_type,
        limit=settings.batch_limit,
        default_hand=settings.default_hand,
        served_for=state.served,
        no_table=state.no_table,
        threads=state.heavy_threads(),
        ready=state.require_kernels,
    )
    chunks = await state.run_heavy(work)
    request.scope[QUERY_METHOD] = "batch"  # a parsed batch, as /grasp labels parsed queries
    return _pieces(chunks)
