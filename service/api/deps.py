"""Typed dependencies: the app state, one store session per request, the admin check."""

from __future__ import annotations

import hmac
from collections.abc import Iterator
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy.orm import Session

from service.api.errors import ApiError
from service.api.state import AppState


async def get_state(request: Request) -> AppState:
    """The app's state; every route takes it through :data:`StateDep`. A coroutine, so FastAPI
    calls it on the event loop (a plain function would cost every request, table queries
    too, a hop to a worker thread)."""
    state: AppState = request.app.state.grasp
    return state


StateDep = Annotated[AppState, Depends(get_state)]


def get_session(state: StateDep) -> Iterator[Session]:
    """A session that commits when the route returns and rolls back when it raises."""
    with state.factory.begin() as session:
        yield session


SessionDep = Annotated[Session, Depends(get_session)]

_bearer = HTTPBearer(auto_error=False, description="GRASP_ADMIN_TOKEN")


def require_admin(
    state: StateDep,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """Admin routes: 403 while no token is configured, 401 without the right one."""
    expected = state.settings.admin_token_bytes()
    if expected is None:
        raise ApiError(
            403,
            "admin_disabled",
            "admin endpoints are disabled: the server has no GRASP_ADMIN_TOKEN",
        )
    challenge = {"WWW-Authenticate": "Bearer"}
    if credentials is None:
        raise ApiError(
            401, "unauthorized", "admin endpoints need Authorization: Bearer <token>",
            headers=challenge,
        )  # fmt: skip
    given = credentials.credentials.encode()
    if not hmac.compare_digest(given, expected):
        raise ApiError(401, "unauthorized", "the bearer token is not valid", headers=challenge)


AdminDep = Depends(require_admin)
