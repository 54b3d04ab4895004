"""Request bodies read by the routes themselves, as FastAPI's own parsing would answer them.

The grasp routes read their raw body and validate it with pydantic's JSON parser
(``model_validate_json``): FastAPI's parsing (``json.loads``, then validation of the Python
objects) costs about as much as a table query. Errors map as FastAPI's handlers map them.
"""

from __future__ import annotations

from typing import TypeVar

from pydantic import BaseModel, ValidationError

from service.api.errors import NOT_JSON, ApiError, validation_failure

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
