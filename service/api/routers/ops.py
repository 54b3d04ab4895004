"""Operations: liveness, readiness and Prometheus metrics."""

from __future__ import annotations

from typing import Any

import pydantic_core
from fastapi import APIRouter
from prometheus_client import CONTENT_TYPE_LATEST, generate_latest
from starlette.responses import Response

from service.api.deps import StateDep
from service.api.errors import ApiError
from service.api.schemas import Health, NotReady, Ready
from service.store.models import utcnow

router = APIRouter(tags=["operations"])


@router.get("/healthz", response_model=Health, summary="The process is alive")
async def healthz() -> dict[str, Any]:
    return {"status": "ok"}


@router.get(
    "/readyz",
    response_model=Ready,
    responses={503: {"model": NotReady, "description": "Not ready yet, and why"}},
    summary="The kernels are compiled and an active table set of the default hand is loaded",
)
async def readyz(state: StateDep) -> Any:
    hand = state.settings.default_hand
    try:
        state.require_kernels()
        if state.served(hand) is None:
            raise state.no_table(hand)
    except ApiError as exc:
        view = state.outlook
        body = {
            **exc.body(),
            "build": view.latest,
            "retry_in_seconds": view.retry_in(utcnow()),
        }
        return Response(
            pydantic_core.to_json(body), status_code=503, media_type="application/json",
            headers=exc.headers,
        )  # fmt: skip
    return {"status": "ready", "tables": state.tables.versions()}


@router.get(
    "/metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}}}},
    summary="Prometheus text format",
)
def metrics(state: StateDep) -> Response:
    return Response(generate_latest(state.metrics.registry), media_type=CONTENT_TYPE_LATEST)
