"""Request bodies read by the routes themselves, as FastAPI's own parsing would answer them, and
the answers they write.

The grasp routes (``POST /grasp``, ``POST /grasp/box``; the batch, off the event loop, through
:func:`parse_json_body` too) read their raw body with :func:`read_body`, which validates it
with pydantic's JSON parser (``model_validate_json``): FastAPI's parsing (``json.loads``, then
validation of the Python objects) costs about as much as a table query. Errors map as
FastAPI's handlers map them. They answer through :func:`json_response`: orjson writes the
answer's plain dicts, lists, floats and strings as they are, where FastAPI's
``response_model`` would validate our own output against its schema first (the schemas still
document the routes; tests check the bytes are the schema's).
"""

from __future__ import annotations

from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError
from starlette.requests import Request
from starlette.responses import Response

from service.api.errors import NOT_JSON, ApiError, validation_failure
from service.api.wire import answer_json
from service.core.answer import GraspAnswer

Body = TypeVar("Body", bound=BaseModel)
UTF8_BOM = b"\xef\xbb\xbf"  # Python's JSON parser, which FastAPI uses, skips it too


def _is_json(content_type: str | None) -> bool:
    """As FastAPI decides: ``application/json`` or ``application/*+json``."""
    if content_type is None:
        return False
    kind = content_type.split(";", 1)[0].strip().lower()
    return kind == "application/json" or (
        kind.startswith("application/") and kind.endswith("+json")
    )


def parse_json_body(model: type[Body], body: bytes, content_type: str | None) -> Body:
    """``body`` validated by ``model`` with pydantic's JSON parser, errors as FastAPI's
    handlers would answer them (an empty body is a missing one)."""
    if not body:
        raise ApiError(422, "invalid_body", "the body is required: a JSON object")
    if not _is_json(content_type):
        raise ApiError(400, "invalid_json", NOT_JSON)
    try:
        return model.model_validate_json(body.removeprefix(UTF8_BOM))
    except ValidationError as exc:
        raise validation_failure(exc.errors()) from None


async def read_body(request: Request, model: type[Body]) -> Body:
    """The request's raw body validated by ``model`` (:func:`parse_json_body`)."""
    return parse_json_body(model, await request.body(), request.headers.get("content-type"))


def json_response(content: GraspAnswer | dict[str, Any]) -> Response:
    """``content`` (a grasp answer, or ``POST /grasp/box``'s answer holding some) as the 200
    answer, written by :func:`service.api.wire.answer_json`."""
    return Response(answer_json(content), media_type="application/json")
