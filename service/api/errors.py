"""The one error schema of the API and the handlers that map every failure onto it.

Every 4xx/5xx body is ``{"error": code, "message": sentence, "field": name | null}`` (plus
``details`` for validation errors with more than one problem). Codes:

====================  ======  ====================================================
code                  status  when
====================  ======  ====================================================
invalid_json          400     the body is not JSON (malformed, or another media type)
invalid_body          422     the body is JSON but not an object of the right shape
missing               422     a required field is absent
invalid_value         422     wrong type, NaN/±inf, ≤ 0, malformed pose, unknown method
out_of_range          422     a size beyond the active table's grid (or the 1 m cap), or one
                              above ``MAX_LENGTH`` (1000 m) in any body
unknown_hand          422     ``hand`` in a body names no stored hand (404 in a path)
ungraspable           422     no valid configuration for this size (``message``: why)
unauthorized          401     admin call without the right bearer token
admin_disabled        403     admin call while ``GRASP_ADMIN_TOKEN`` is not set
not_found             404     unknown route, table set, job, or a file a hand has not stored
method_not_allowed    405     known route, other method
build_running         409     a second build while one is queued or running
conflict              409     activating a set that is not ready, cancelling a finished job
too_many_items        413     a batch above ``GRASP_BATCH_LIMIT`` items
body_too_large        413     a body above ``GRASP_MAX_BODY_BYTES``, refused before it is read
no_table              503     no active table set for the hand (a build is running or needed)
warming_up            503     the kernels are still being compiled or loaded (``Retry-After``)
internal_error        500     a bug: logged with its traceback, which never leaves the server
====================  ======  ====================================================

Domain code raises :class:`ApiError` (or a store error, mapped here); no ``HTTPException``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any, Literal

import pydantic_core
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from pydantic import BaseModel, Field
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.responses import Response

from service.store import errors as store_errors

log = logging.getLogger("service.api")


ErrorCode = Literal[
    "invalid_json",
    "invalid_body",
    "missing",
    "invalid_value",
    "out_of_range",
    "unknown_hand",
    "ungraspable",
    "unauthorized",
    "admin_disabled",
    "not_found",
    "method_not_allowed",
    "build_running",
    "conflict",
    "too_many_items",
    "body_too_large",
    "no_table",
    "grasp_type_not_served",
    "warming_up",
    "internal_error",
    "http_error",
]


class ErrorDetail(BaseModel):
    field: str | None
    message: str


class ErrorBody(BaseModel):
    """The body of every error response."""

    error: ErrorCode = Field(description="what went wrong, one of a fixed set of codes")
    message: str = Field(description="a sentence naming the field and the reason")
    field: str | None = Field(None, description="the request field at fault, dotted")
    details: list[ErrorDetail] | None = Field(
        None,
        description="every problem, when validation found more than one",
        exclude_if=lambda value: value is None,  # absent, as in every other error body
    )


class ApiError(Exception):
    """A failure with its HTTP status, error code, sentence and (optionally) the field."""

    def __init__(
        self,
        status: int,
        code: ErrorCode,
        message: str,
        field: str | None = None,
        headers: Mapping[str, str] | None = None,
        details: list[dict[str, Any]] | None = None,
    ) -> None:
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message
        self.field = field
        self.headers = dict(headers or {})
        self.details = details

    def body(self) -> dict[str, Any]:
        body: dict[str, Any] = {"error": self.code, "message": self.message, "field": self.field}
        if self.details is not None:
            body["details"] = self.details
        return body

    def response(self) -> Response:
        return error_response(
            self.status, self.code, self.message, self.field,
            details=self.details, headers=self.headers,
        )  # fmt: skip


def error_response(
    status: int,
    code: ErrorCode,
    message: str,
    field: str | None = None,
    *,
    details: list[dict[str, Any]] | None = None,
    headers: Mapping[str, str] | None = None,
) -> Response:
    body: dict[str, Any] = {"error": code, "message": message, "field": field}
    if details is not None:
        body["details"] = details
    return Response(
        pydantic_core.to_json(body, inf_nan_mode="null"),
        status_code=status,
        media_type="application/json",
        headers=dict(headers or {}),
    )


def error_responses(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """The ``responses=`` entry of a route for the error statuses it can answer."""
    return {status: {"model": ErrorBody, "description": _REASONS[status]} for status in statuses}


_REASONS = {
    400: "The body is not JSON",
    401: "Missing or wrong bearer token",
    403: "Admin endpoints are disabled (no GRASP_ADMIN_TOKEN)",
    404: "Not found",
    409: "Conflict with the current state",
    413: "A body over GRASP_MAX_BODY_BYTES, or a batch of too many items",
    422: "Invalid input, or an ungraspable object",
    500: "Internal error",
    503: "Not ready: no active table set, or the kernels are still loading",
}


# --- validation errors -----------------------------------------------------------------------


def field_name(loc: Sequence[int | str]) -> str | None:
    """``("body", "object_pose", "orientation", 2)`` → ``"object_pose.orientation"``."""
    parts = [str(p) for p in loc if not isinstance(p, int)]
    if parts and parts[0] in ("body", "query", "path", "header"):
        parts = parts[1:]
    return ".".join(parts) or None


def _describe(value: Any) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, str):
        return f"the string {value[:40]!r}"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        text = repr(value)
        return text if len(text) <= 40 else text[:20] + "…"
    return f"a JSON {type(value).__name__.replace('dict', 'object').replace('list', 'array')}"


def _sentence(error: Mapping[str, Any], name: str | None, whole: str = "the body") -> str:
    kind = error.get("type", "")
    value = error.get("input")
    what = name or whole
    index = next((p for p in reversed(error.get("loc", ())) if isinstance(p, int)), None)
    if index is not None:
        what = f"{what}[{index}]"
    ctx = error.get("ctx") or {}
    if kind == "missing":
        return f"{what} is required"
    if kind in ("finite_number", "float_type") and type(value) is int:
        digits = len(str(abs(value)))
        return f"{what} must be a number in float range, got an integer of {digits} digits"
    if kind == "finite_number":
        return f"{what} must be a finite number, got {_describe(value)}"
    if kind == "float_type":
        return f"{what} must be a number, got {_describe(value)}"
    if kind == "out_of_range":  # a length above schemas.MAX_LENGTH
        return f"{what} must be at most {ctx.get('le')} m, got {_describe(value)}"
    if kind == "greater_than":
        return f"{what} must be > {ctx.get('gt')}, got {_describe(value)}"
    if kind in ("too_short", "too_long"):
        length = len(value) if isinstance(value, Sequence) else "?"
        expected = ctx.get("min_length") if kind == "too_short" else ctx.get("max_length")
        return f"{what} must have exactly {expected} numbers, got {length}"
    if kind == "literal_error":
        return f"{what} must be one of {ctx.get('expected')}, got {_describe(value)}"
    if kind == "extra_forbidden":
        return f"{what} is not a known field"
    if kind in ("model_attributes_type", "dict_type", "model_type"):
        return f"{what} must be a JSON object, got {_describe(value)}"
    if kind == "string_type":
        return f"{what} must be a string, got {_describe(value)}"
    msg = str(error.get("msg", "is invalid"))
    if msg.startswith("Value error, "):
        msg = msg.removeprefix("Value error, ")
    return f"{what}: {msg[:1].lower()}{msg[1:]}"


NOT_JSON = "the body must be JSON sent as Content-Type: application/json"


def json_error_position(error: Mapping[str, Any], document: str) -> Mapping[str, Any]:
    """FastAPI's ``json_invalid`` error (Python's parser: its reason in ``ctx``, the character
    offset last in ``loc``) with the line and column added to the reason, as pydantic's parser
    (the grasp routes') says them; any other error as it is."""
    loc = error.get("loc", ())
    ctx = error.get("ctx") or {}
    if error.get("type") != "json_invalid" or not loc or type(loc[-1]) is not int:
        return error
    pos = min(loc[-1], len(document))
    line = document.count("\n", 0, pos) + 1
    column = pos - document.rfind("\n", 0, pos)
    reason = f"{ctx.get('error', 'malformed JSON')} at line {line} column {column}"
    return {**error, "ctx": {**ctx, "error": reason}}


def validation_failure(errors: Sequence[Mapping[str, Any]]) -> ApiError:
    """The first problem as the error (with all problems in ``details``)."""
    first = errors[0]
    if first.get("type") == "json_invalid":
        reason = (first.get("ctx") or {}).get("error", "malformed JSON")
        return ApiError(400, "invalid_json", f"the body is not valid JSON: {reason}")
    if isinstance(first.get("input"), bytes | bytearray):
        return ApiError(400, "invalid_json", NOT_JSON)
    items: list[dict[str, Any]] = []
    for error in errors:
        where = field_name(error.get("loc", ()))
        items.append({"field": where, "message": _sentence(error, where)})
    name: str | None = items[0]["field"]
    code = _code(name, first)
    message: str = items[0]["message"]
    if len(items) > 1:
        message += f" (and {len(items) - 1} more problem{'s' if len(items) > 2 else ''})"
    return ApiError(422, code, message, name, details=items if len(items) > 1 else None)


def validation_error(errors: Sequence[Mapping[str, Any]]) -> Response:
    return validation_failure(errors).response()


def _code(name: str | None, first: Mapping[str, Any]) -> ErrorCode:
    if name is None:
        return "invalid_body"
    kind = first.get("type")
    if kind == "missing":
        return "missing"
    return "out_of_range" if kind == "out_of_range" else "invalid_value"


def item_error(errors: Sequence[Mapping[str, Any]]) -> ApiError:
    """A batch item's first validation problem."""
    first = errors[0]
    name = field_name(first.get("loc", ()))
    return ApiError(422, _code(name, first), _sentence(first, name, "the item"), name)


# --- handlers --------------------------------------------------------------------------------


def _store_error(exc: store_errors.StoreError) -> ApiError:
    if isinstance(exc, store_errors.HandNotFound):
        return ApiError(404, "unknown_hand", str(exc))
    if isinstance(exc, store_errors.NotFoundError):
        return ApiError(404, "not_found", str(exc))
    if isinstance(exc, store_errors.JobAlreadyRunning):
        return ApiError(409, "build_running", f"{exc}; one build at a time")
    return ApiError(409, "conflict", str(exc))


def install_handlers(app: FastAPI) -> None:
    """Map every exception to the error schema; nothing else reaches the client."""

    async def on_api_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, ApiError)
        return exc.response()

    async def on_store_error(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, store_errors.StoreError)
        return await on_api_error(request, _store_error(exc))

    async def on_validation(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, RequestValidationError)
        errors = list(exc.errors()) or [{"type": "invalid", "loc": ()}]
        if isinstance(exc.body, str):  # FastAPI's own parse: the document, for the position
            errors[0] = json_error_position(errors[0], exc.body)
        return validation_error(errors)

    async def on_http(request: Request, exc: Exception) -> Response:
        assert isinstance(exc, StarletteHTTPException)
        status = exc.status_code
        code: ErrorCode
        if status == 404:
            code, message = "not_found", f"no route {request.url.path}"
        elif status == 400:  # FastAPI's answer to a body it cannot even decode
            code, message = "invalid_json", "the body is not valid JSON: it cannot be decoded"
        elif status == 405:
            code, message = "method_not_allowed", f"{request.method} is not allowed here"
        else:
            code, message = "http_error", str(exc.detail)
        return error_response(status, code, message, headers=exc.headers)

    async def on_exception(request: Request, exc: Exception) -> Response:
        log.error(
            "unhandled error",
            exc_info=exc,
            extra={"path": request.url.path, "method": request.method},
        )
        return error_response(500, "internal_error", "internal error; it has been logged")

    app.add_exception_handler(ApiError, on_api_error)
    app.add_exception_handler(store_errors.StoreError, on_store_error)
    app.add_exception_handler(RequestValidationError, on_validation)
    app.add_exception_handler(StarletteHTTPException, on_http)
    app.add_exception_handler(Exception, on_exception)
