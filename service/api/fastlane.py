"""A fast lane for the hot path: ``POST /grasp`` by the table, as plain ASGI.

Why: FastAPI's per-request machinery (routing, dependency solving, body parsing through
``json.loads``, response handling) costs about as much as the whole table query (~70 µs), and
the design's target is POST /grasp at ≥ 80% of the throughput of a trivial FastAPI endpoint.
This middleware answers exactly one case itself: ``POST /grasp`` with a JSON body that
validates as :class:`GraspRequest` (pydantic's Rust JSON parser) and ``method`` "table". It
runs the same query functions and error mapping as the route, so answers are byte-identical (a
test checks it). Everything else, including every body that fails validation (so error
messages are FastAPI's and the handlers'), the optimal method and other content types, goes to
the FastAPI app with the body replayed. The route stays declared for OpenAPI and as the
reference. ``GRASP_FAST_LANE=false`` turns the lane off.
"""

from __future__ import annotations

from typing import Any

import pydantic_core
from pydantic import ValidationError
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import ApiError
from service.api.query import table_query
from service.api.schemas import GraspRequest

_JSON = (b"content-type", b"application/json")


async def _read_body(receive: Receive) -> tuple[bytes, list[Message]]:
    chunks = []
    messages = []
    while True:
        message = await receive()
        messages.append(message)
        if message["type"] != "http.request":
            break
        chunks.append(message.get("body", b""))
        if not message.get("more_body", False):
            break
    return b"".join(chunks), messages


def _replay(messages: list[Message], receive: Receive) -> Receive:
    pending = list(messages)

    async def replayed() -> Message:
        if pending:
            return pending.pop(0)
        return await receive()

    return replayed


def _is_json(scope: Scope) -> bool:
    for name, value in scope["headers"]:
        if name == b"content-type":
            return value.split(b";")[0].strip().lower() == b"application/json"
    return False


class GraspFastLane:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app
        self._route: Any = None

    def _route_of(self, scope: Scope) -> Any:
        if self._route is None:
            routes = getattr(scope["app"], "routes", [])
            self._route = next((r for r in routes if getattr(r, "path", None) == "/grasp"), None)
        return self._route

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if (
            scope["type"] != "http"
            or scope["path"] != "/grasp"
            or scope["method"] != "POST"
            or not _is_json(scope)
        ):
            await self.app(scope, receive, send)
            return
        body, messages = await _read_body(receive)
        try:
            request = GraspRequest.model_validate_json(body)
        except ValidationError:
            request = None
        if request is None or request.method != "table":
            await self.app(scope, _replay(messages, receive), send)
            return
        state = scope["app"].state.grasp
        headers = [_JSON]
        try:
            payload = pydantic_core.to_json(table_query(state, request), inf_nan_mode="null")
            status = 200
        except ApiError as exc:
            payload = pydantic_core.to_json(exc.body(), inf_nan_mode="null")
            status = exc.status
            headers += [(k.lower().encode(), v.encode()) for k, v in exc.headers.items()]
        scope["route"] = self._route_of(scope)  # the metrics label, as for the route
        headers.append((b"content-length", str(len(payload)).encode()))
        await send({"type": "http.response.start", "status": status, "headers": headers})
        await send({"type": "http.response.body", "body": payload})
