"""Read endpoints for the shipped hand models, including their URDF."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path
from starlette.responses import Response

from service.api.deps import StateDep
from service.api.errors import ApiError, error_responses
from service.api.schemas import HandDetail, HandSummary
from service.api.served import HandContext, hand_context, shipped_hands
from service.core.urdf import urdf_from_hand

router = APIRouter(prefix="/hands", tags=["hands"])


def _context(name: str) -> HandContext:
    if name not in shipped_hands():
        raise ApiError(
            404,
            "unknown_hand",
            f"unknown hand {name!r}; available: {', '.join(sorted(shipped_hands()))}",
            "name",
        )
    return hand_context(name)


def _active(state: StateDep, name: str) -> int | None:
    served = state.served(name)
    return None if served is None else served.version


@router.get("", response_model=list[HandSummary])
def list_hands(state: StateDep) -> list[dict[str, Any]]:
    out = []
    for name in sorted(shipped_hands()):
        ctx = hand_context(name)
        out.append(
            {
                "name": name,
                "root_link": ctx.model.root_link,
                "tip_radius": ctx.model.tip_radius,
                "joints": ctx.joint_names,
                "active_table_version": _active(state, name),
            }
        )
    return out


HandName = Annotated[str, Path(max_length=64, description="a hand's name (GET /hands)")]


@router.get("/{name}", response_model=HandDetail, responses=error_responses(404, 422))
def get_hand(name: HandName, state: StateDep) -> dict[str, Any]:
    ctx = _context(name)
    data = ctx.model.as_dict()
    data["actuated_joints"] = ctx.joint_names
    data["active_table_version"] = _active(state, name)
    return data


@router.get(
    "/{name}/urdf",
    response_class=Response,
    responses={
        200: {"content": {"application/xml": {"schema": {"type": "string"}}}},
        **error_responses(404, 422),
    },
)
def get_urdf(name: HandName) -> Response:
    return Response(urdf_from_hand(_context(name).model), media_type="application/xml")
