"""``POST /grasp/box``: a perceived box and its pose in, the hand's ranked grasps out, each a
full answer in the caller's world frame (:mod:`service.core.box.grasps`)."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi import APIRouter, Request

from service.api.errors import ApiError, error_responses
from service.api.query import execution_over, served_table
from service.api.schemas import BoxGraspRequest, BoxGraspResponse
from service.api.state import AppState
from service.core.answer import Pose
from service.core.box.grasps import FRAMES, Box, BoxRefusal, Support, box_grasps

router = APIRouter(tags=["grasp"])


@router.post(
    "/grasp/box",
    response_model=BoxGraspResponse,
    responses=error_responses(400, 422, 503),
    summary="Ranked grasps of an oriented box, in the world frame",
)
async def grasp_box(body: BoxGraspRequest, request: Request) -> dict[str, Any]:
    state: AppState = request.app.state.grasp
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
                "q": c.answer["quality"]["q"],
                "support_clearance": c.support_clearance,
                "answer": c.answer,
            }
            for c in result
        ],
    }
