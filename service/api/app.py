"""The app factory: ``create_app(settings)``; nothing happens at import.

The lifespan migrates the store and loads the active table sets before the first request (see
:mod:`service.api.state`); ``uvicorn --factory service.api.app:app_from_environment`` (what
``python -m service`` runs with several workers) also sets up logging (``GRASP_LOG_FORMAT``).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial

from fastapi import FastAPI
from fastapi.concurrency import run_in_threadpool
from fastapi.telemetry import TelemetryConfig

from service.api import errors
from service.api.body_limit import BodyLimitMiddleware
from service.api.docs import install_docs
from service.api.examples import install_openapi
from service.api.metrics import Metrics, MetricsMiddleware
from service.api.routers import admin, box, grasp, hands, ops, tables
from service.api.schemas import BoxGraspRequest, GraspBatchRequest, GraspRequest
from service.api.state import AppState
from service.api.viewer import install_viewer
from service.logs import configure_logging
from service.settings import Settings, get_settings

log = logging.getLogger("service")

DESCRIPTION = """\
Grasp configurations for multi-fingered hands by wrist-position parameterization
(Suárez & Färber, IFAC 2006). SI units (metres, radians), quaternions `[x, y, z, w]`.

Every error answers `{"error": code, "message": sentence, "field": name | null}` (schema
`ErrorBody`): `invalid_json` 400; `invalid_body`, `missing`, `invalid_value`, `out_of_range`,
`unknown_hand`, `ungraspable` 422; `unauthorized` 401; `admin_disabled` 403; `not_found` 404;
`build_running`, `conflict` 409; `too_many_items`, `body_too_large` 413; `no_table`,
`warming_up` 503; `internal_error` 500. A body over `GRASP_MAX_BODY_BYTES` is refused (413
`body_too_large`) by every route, before it is read.
"""


# FastAPI's OpenTelemetry integration switched off (GRASP_OPENTELEMETRY=false).
NO_TELEMETRY: TelemetryConfig = {"tracing": False, "metrics": False, "logs": False}


def create_app(settings: Settings | None = None, *, tune: bool = False) -> FastAPI:
    """The service's FastAPI app, configured by ``settings`` (default: the environment);
    ``tune``: it is the process's server (``python -m service``), see ``AppState.start``."""
    settings = settings or get_settings()
    metrics = Metrics()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        state = await run_in_threadpool(partial(AppState.start, settings, metrics, tune=tune))
        app.state.grasp = state
        loop = type(asyncio.get_running_loop())
        log.info("event loop", extra={"loop": f"{loop.__module__}.{loop.__qualname__}"})
        try:
            yield
        finally:
            await run_in_threadpool(state.stop)

    app = FastAPI(
        title="Grasp configuration service",
        version="0.1.0",
        description=DESCRIPTION,
        lifespan=lifespan,
        responses=errors.error_responses(413, 500),  # every route; each lists its own others
        docs_url=None,
        redoc_url=None,
        telemetry=None if settings.opentelemetry else NO_TELEMETRY,
    )
    errors.install_handlers(app)
    # Inside the metrics (the last added is the outermost): a refused body is counted too.
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(MetricsMiddleware, metrics=metrics, log_requests=settings.access_log)
    for module in (grasp, box, hands, tables, admin, ops):
        app.include_router(module.router)
    install_docs(app)
    install_viewer(app)
    install_openapi(app, [GraspRequest, GraspBatchRequest], [BoxGraspRequest])
    return app


def app_from_environment() -> FastAPI:
    """Factory for ``uvicorn --factory``: settings and log format from the environment."""
    settings = get_settings()
    configure_logging(settings.log_level, settings.log_format)
    return create_app(settings, tune=True)
