"""Operations: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.responses import Response

from service.api.deps import StateDep
from service.api.errors import error_responses
from service.api.query import no_table
from service.api.schemas import Health, Ready

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
async def healthz() -> dict[str, Any]:
    return {"status": "ok"}


@router.get(
    "/readyz",
    response_model=Ready,
    responses=error_responses(503),
    summary="An active table set of the default hand is loaded",
)
async def readyz(state: StateDep) -> dict[str, Any]:
    hand = state.settings.default_hand
    if state.served(hand) is None:
        raise no_table(hand, state.runner.note)
    return {"status": "ready", "tables": state.tables.versions()}


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
    summary="Prometheus text format",
)
def metrics(state: StateDep) -> Response:
    return Response(generate_latest(state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
