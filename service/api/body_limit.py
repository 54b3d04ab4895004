"""Every request body is bounded (``GRASP_MAX_BODY_BYTES``): a larger one is refused with 413
``body_too_large`` before the app reads it, and before any route runs.

Plain ASGI, as :class:`service.api.metrics.MetricsMiddleware` (Starlette's
``BaseHTTPMiddleware`` costs a large share of a table query). A request that declares its
``Content-Length`` (every ``POST /grasp`` a client library sends) costs one look-up in the
headers and is passed on untouched, or refused unread. One without it (a chunked body) is read
here, counting its bytes as they arrive, and refused as soon as they pass the limit, without
reading the rest; the app then gets the chunks read, as they came.
"""

from __future__ import annotations

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.errors import error_response

CONTENT_LENGTH = b"content-length"


def _declared_length(scope: Scope) -> int | None:
    """The request's ``Content-Length``; None without one (or a malformed one, which the
    server refuses before the app sees it)."""
    for name, value in scope["headers"]:
        if name == CONTENT_LENGTH:
            try:
                return int(value)
            except ValueError:
                return None
    return None


class BodyLimitMiddleware:
    """413 ``body_too_large`` for a request body over ``max_bytes``."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = _declared_length(scope)
        if declared is not None:
            if declared > self.max_bytes:
                await self._refuse(scope, receive, send, f"the body is {declared:,} bytes")
                return
            await self.app(scope, receive, send)
            return
        read: list[Message] = []
        size = 0
        while True:
            message = await receive()
            read.append(message)
            if message["type"] != "http.request":  # the client went away
                break
            size += len(message.get("body", b""))
            if size > self.max_bytes:
                await self._refuse(scope, receive, send, f"the body is at least {size:,} bytes")
                return
            if not message.get("more_body", False):
                break
        pending = iter(read)

        async def replay() -> Message:
            for message in pending:
                return message
            return await receive()

        await self.app(scope, replay, send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send, what: str) -> None:
        response = error_response(
            413, "body_too_large",
            f"{what}; this server takes at most {self.max_bytes:,} (GRASP_MAX_BODY_BYTES)",
            headers={"Connection": "close"},  # the rest of the body is not read
        )  # fmt: skip
        await response(scope, receive, send)
