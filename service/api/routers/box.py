"""``POST /grasp/box``: a perceived box and its pose in, the hand's ranked grasps out, each a
full answer in the caller's world frame (:mod:`service.core.box.grasps`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Request
from starlette.responses import Response

from service.api.body import json_response, read_body
from service.api.deps import StateDep
from service.api.errors import ApiError, error_responses
from service.api.examples import request_body
from service.api.query import execution_over, served_table
from service.api.schemas import BoxGraspRequest, BoxGraspResponse
from service.core.answer import Pose
from service.core.box.search import FRAMES
from service.core.grasp import Box, BoxGrasp, BoxRefusal, Support, box_grasps
from service.core.table.grasp_table import GraspTable

router = APIRouter(tags=["grasp"])


@router.post(
    "/grasp/box",
    response_model=BoxGraspResponse,
    responses=error_responses(400, 422, 503),
    summary="Ranked grasps of an oriented box, in the world frame",
    openapi_extra=request_body(BoxGraspRequest),
)
async def grasp_box(request: Request, state: StateDep) -> Response:
    body = await read_body(request, BoxGraspRequest)
    table = served_table(state, body.hand).table
    pose = Pose.from_position_quaternion(body.box.pose.position, body.box.pose.orientation)
    box = Box(np.array(body.box.size), np.array(pose.rot).reshape(3, 3), np.array(pose.pos))
    support = (
        None
        if body.support is None
        else Support(np.array(body.support.normal), float(body.support.offset))
    )
    asked = body.execution
    execution = None if asked is None else execution_over(table.model, asked)
    dedupe = body.symmetric == "dedupe"
    result = await state.run_heavy(
        lambda: box_grasps(
            table,
            box,
            support=support,
            max_candidates=body.max_candidates,
            dedupe=dedupe,
            execution=execution,
        )
    )
    if isinstance(result, BoxRefusal):
        raise ApiError(422, "ungraspable", result.message)
    return json_response(_ranked(table, result))


def _ranked(table: GraspTable, result: list[BoxGrasp]) -> dict[str, Any]:
    """The answer, in the schema's field order (as FastAPI's ``response_model`` wrote it)."""
    return {
        "hand": table.hand,
        "table_version": table.version,
        "count": len(result),
        "considered": len(FRAMES),
        "candidates": [
            {
                "rank": c.rank,
                "box_axes": {
                    "width": c.width_axis,
                    "approach_face": c.approach_face,
                    "thumb_face": c.thumb_face,
                },
                "depth": c.depth,
                "width": c.width,
                "q": c.answer.q,
                "support_clearance": c.support_clearance,
                "answer": c.answer,
            }
            for c in result
        ],
    }
