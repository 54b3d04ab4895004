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
from service.api.query import default_kinds, execution_over, served_table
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
    kinds = [body.grasp_type] if body.grasp_type else default_kinds(state, body.hand)
    tables = [served_table(state, body.hand, kind).table for kind in kinds]
    pose = Pose.from_position_quaternion(body.box.pose.position, body.box.pose.orientation)
    box = Box(np.array(body.box.size), np.array(pose.rot).reshape(3, 3), np.array(pose.pos))
    support = (
        None
        if body.support is None
        else Support(np.array(body.support.normal), float(body.support.offset))
    )
    asked = body.execution
    execution = None if asked is None else execution_over(tables[0].model, asked)
    dedupe = body.symmetric == "dedupe"

    def each_type() -> tuple[list[tuple[GraspTable, BoxGrasp]], list[str], int]:
        """The types' grasps in the order tried, until ``max_candidates`` are found (a later
        type could only follow them); the refusals of the types that gave none; how many
        types were searched."""
        ranked: list[tuple[GraspTable, BoxGrasp]] = []
        refusals = []
        searched = 0
        for table in tables:
            wanted = body.max_candidates - len(ranked)
            if wanted <= 0:
                break
            found = box_grasps(table, box, support=support, max_candidates=wanted,
                               dedupe=dedupe, execution=execution)  # fmt: skip
            searched += 1
            if isinstance(found, BoxRefusal):
                refusals.append(
                    f"{table.grasp_type}: {found.message}" if len(tables) > 1 else found.message
                )
            else:
                ranked.extend((table, c) for c in found)
        return ranked, refusals, searched

    ranked, refusals, searched = await state.run_heavy(each_type)
    if not ranked:
        raise ApiError(422, "ungraspable", "; ".join(refusals))
    return json_response(_ranked(ranked, searched))


def _ranked(ranked: list[tuple[GraspTable, BoxGrasp]], n_searched: int) -> dict[str, Any]:
    """The answer, in the schema's field order (as FastAPI's ``response_model`` wrote it):
    the types in the order tried, each type's grasps in its own rank order; ``n_searched``
    types were searched."""
    first = ranked[0][0]
    return {
        "hand": first.hand,
        "table_version": first.version,
        "count": len(ranked),
        "considered": len(FRAMES) * n_searched,
        "candidates": [
            {
                "rank": rank,
                "grasp_type": table.grasp_type,
                "box_axes": {
                    "width": c.width_axis,
                    "approach_face": c.approach_face,
                    "thumb_face": c.thumb_face,
                },
                "depth": c.depth,
                "width": c.width,
                "q": c.answer.q,
                "support_clearance": c.support_clearance,
                "slide": c.slide,
                "answer": c.answer,
            }
            for rank, (table, c) in enumerate(ranked, start=1)
        ],
    }
