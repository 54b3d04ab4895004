"""Read endpoints for the stored hands (shipped and imported), with their URDF and mapping."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Path
from starlette.responses import Response

from service.api.deps import SessionDep, StateDep
from service.api.errors import ApiError, error_responses
from service.api.placement import place_hand
from service.api.schemas import HandDetail, HandSummary
from service.api.served import KnownHand, ServedTable
from service.api.view_schemas import ForwardKinematicsRequest, ForwardKinematicsResponse
from service.core.hand.model import HandModel
from service.core.hand.roles import FINGER_ROLES
from service.store import repository

router = APIRouter(prefix="/hands", tags=["hands"])

HandName = Annotated[str, Path(max_length=64, description="a hand's name (GET /hands)")]


def _known(state: StateDep, session: SessionDep, name: str) -> KnownHand:
    """A hand the server knows; the store is read again first if it is new (an import since
    the last poll), and 404 ``unknown_hand`` if the store has none of that name."""
    known = state.hands.get(name)
    if known is None:
        state.hands.refresh(session)
        known = state.hands.get(name)
    if known is None:
        raise ApiError(
            404,
            "unknown_hand",
            f"unknown hand {name!r}; available: {', '.join(state.hands.names())}",
            "name",
        )
    return known


def _active(state: StateDep, name: str) -> int | None:
    return _version(state.served(name))


def _version(served: ServedTable | None) -> int | None:
    return None if served is None else served.version


def _fingertips(model: HandModel) -> dict[str, dict[str, Any]]:
    return {
        role: {"link": model.tip(role).link, "radius": model.tip(role).radius}
        for role in FINGER_ROLES
    }


def _summary(state: StateDep, name: str, known: KnownHand) -> dict[str, Any]:
    model = known.model
    return {
        "name": name,
        "root_link": model.root_link,
        "joints": model.actuated_joint_names,
        "fingertips": _fingertips(model),
        "shipped": known.shipped,
        "default": name == state.settings.default_hand,
        "active_table_version": _active(state, name),
        "grasp_types": [
            {
                "name": kind.name,
                "roles": list(kind.used_roles),
                "description": kind.summary,
                "active_table_version": _version(state.served(name, kind.name)),
            }
            for kind in model.grasp_types
        ],
    }


@router.get("", response_model=list[HandSummary])
def list_hands(state: StateDep, session: SessionDep) -> list[dict[str, Any]]:
    """Every stored hand, shipped and imported, with the table set served for it."""
    state.hands.refresh(session)  # one small query: a hand imported a moment ago is listed
    return [_summary(state, name, known) for name, known in sorted(state.hands.hands().items())]


@router.get("/{name}", response_model=HandDetail, responses=error_responses(404, 422))
def get_hand(name: HandName, state: StateDep, session: SessionDep) -> dict[str, Any]:
    known = _known(state, session, name)
    data = known.model.as_dict()
    tree = data["joints"]  # the summary's "joints" are the actuated names; here, every joint
    data.update(_summary(state, name, known))
    data["joints"] = tree
    data["actuated_joints"] = known.model.actuated_joint_names
    return data


def _stored_text(session: SessionDep, name: str, what: str) -> str:
    text: str | None = getattr(repository.get_hand(session, name), what)
    if text is None:
        raise ApiError(
            404,
            "not_found",
            f"hand {name!r} has no stored {what}: it was stored before hands kept their URDF "
            "and mapping; import it again with `python -m offline hand import`",
        )
    return text


@router.get(
    "/{name}/urdf",
    response_class=Response,
    responses={
        200: {"content": {"application/xml": {"schema": {"type": "string"}}}},
        **error_responses(404, 422),
    },
    summary="The hand's URDF, as shipped or imported",
)
def get_urdf(name: HandName, state: StateDep, session: SessionDep) -> Response:
    _known(state, session, name)
    return Response(_stored_text(session, name, "urdf"), media_type="application/xml")


@router.get(
    "/{name}/mapping",
    response_class=Response,
    responses={
        200: {"content": {"application/json": {"schema": {"type": "object"}}}},
        **error_responses(404, 422),
    },
    summary="The hand's mapping file (docs/hands.md), as shipped or imported",
)
def get_mapping(name: HandName, state: StateDep, session: SessionDep) -> Response:
    _known(state, session, name)
    return Response(_stored_text(session, name, "mapping"), media_type="application/json")


@router.post(
    "/{name}/forward_kinematics",
    response_model=ForwardKinematicsResponse,
    responses=error_responses(400, 404, 422, 503),
    summary="Every link's pose and the collision geometry for a joint vector and wrist pose",
)
def forward_kinematics(
    name: HandName, body: ForwardKinematicsRequest, state: StateDep, session: SessionDep
) -> dict[str, Any]:
    """The forward kinematics of the hand's URDF tree (angles are not clamped to the joint
    limits), with its collision boxes and fingertip spheres placed: what ``/viewer`` draws.
    Pass an answer's ``postures.pregrasp`` with its ``approach.pregrasp_wrist``, or
    ``joints``/``postures.grasp``/``postures.squeeze`` with its ``wrist``."""
    known = _known(state, session, name)
    state.require_kernels()
    return place_hand(known.model, body)
