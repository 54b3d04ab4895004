"""OpenAPI for the routes that read their own body: the request schemas and examples.

Request examples are inputs, written here. Answer examples are real answers of the default
build (the paper's 1 mm grid, table set 1), recorded in ``openapi_examples.json`` by
``python -m service.api.record_examples DATABASE_URL`` (a test checks they still fit the
schemas; the recorder runs the app, so it is a module of its own, which the app never imports).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from functools import lru_cache
from importlib import resources
from typing import Any

from fastapi import FastAPI
from fastapi.encoders import jsonable_encoder
from fastapi.openapi.models import Schema
from fastapi.openapi.utils import get_openapi
from pydantic import BaseModel
from pydantic.json_schema import models_json_schema

EXAMPLES_FILE = "openapi_examples.json"
REF = "#/components/schemas/{model}"

REQUESTS: dict[str, dict[str, Any]] = {
    "GraspRequest": {
        "table": {
            "summary": "By the table (the default method)",
            "value": {"height": 0.05, "width": 0.06},
        },
        "world": {
            "summary": "With the object's pose: the answer is in the same world frame",
            "value": {
                "height": 0.05,
                "width": 0.06,
                "hand": "allegro_right",
                "object_pose": {"position": [0.5, 0.0, 0.8], "orientation": [0, 0, 0, 1]},
            },
        },
        "optimal": {
            "summary": "By the full search (two searches of ~5 ms)",
            "value": {"height": 0.05, "width": 0.06, "method": "optimal"},
        },
        "execution": {
            "summary": "A harder squeeze for a stiffer controller, more pre-grasp clearance",
            "value": {
                "height": 0.05,
                "width": 0.06,
                "execution": {"clearance": 0.02, "force": 2.0, "stiffness": 5.0},
            },
        },
    },
    "GraspBatchRequest": {
        "three": {
            "summary": "Three objects; the third is ungraspable",
            "value": {
                "items": [
                    {"height": 0.05, "width": 0.06},
                    {"height": 0.02, "width": 0.035},
                    {"height": 0.2, "width": 0.2},
                ]
            },
        }
    },
}


@lru_cache(maxsize=1)
def recorded() -> dict[str, Any]:
    """The recorded answers: ``{"answer": ..., "batch": ..., "errors": {code: body}}``."""
    text = resources.files("service.api").joinpath(EXAMPLES_FILE).read_text()
    data: dict[str, Any] = json.loads(text)
    return data


def request_body(model: type[BaseModel]) -> dict[str, Any]:
    """``openapi_extra`` for a route that validates ``model`` from its raw body."""
    return {
        "requestBody": {
            "required": True,
            "content": {"application/json": {"schema": {"$ref": REF.format(model=model.__name__)}}},
        }
    }


# Answer examples per route, added after FastAPI has generated the document: FastAPI drops
# every null from examples it is given, and an answer's nulls are part of its shape.
ANSWERS = {
    "/grasp": {"table": ("POST /grasp {height: 0.05, width: 0.06}", "answer")},
    "/grasp/batch": {"three": ("the three-object batch", "batch")},
}


def error_examples(status: int) -> dict[str, Any]:
    """Recorded error bodies answered with ``status``, as OpenAPI examples."""
    errors: dict[str, dict[str, Any]] = recorded()["errors"]
    return {
        code: {"summary": code, "value": entry["body"]}
        for code, entry in errors.items()
        if entry["status"] == status
    }


def _as_fastapi_writes(schema: dict[str, Any]) -> dict[str, Any]:
    """A component schema as FastAPI writes those of the models it parses itself: through its
    ``Schema`` model (its key order) without nulls (no ``"default": null``)."""
    written: dict[str, Any] = jsonable_encoder(
        Schema.model_validate(schema), by_alias=True, exclude_none=True
    )
    return written


def install_openapi(
    app: FastAPI,
    body_models: list[type[BaseModel]],
    parsed_models: Sequence[type[BaseModel]] = (),
) -> None:
    """Generate the app's OpenAPI with the models of the bodies the routes read themselves
    among its components (FastAPI only adds the models of parameters it parses itself) and the
    recorded error examples.

    ``body_models`` are written as pydantic writes them, after FastAPI's own; ``parsed_models``
    (and the models they hold) as FastAPI writes the models it parses, sorted among its own:
    ``BoxGraspRequest``, which FastAPI parsed until ``POST /grasp/box`` read its own body,
    keeps the document it had.
    """

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        spec = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        components = spec.setdefault("components", {}).setdefault("schemas", {})
        if parsed_models:
            _, defs = models_json_schema(
                [(m, "validation") for m in parsed_models], ref_template=REF
            )
            for name, schema in defs.get("$defs", {}).items():
                components.setdefault(name, _as_fastapi_writes(schema))
            components = spec["components"]["schemas"] = dict(sorted(components.items()))
        _, defs = models_json_schema([(m, "validation") for m in body_models], ref_template=REF)
        for name, schema in defs.get("$defs", {}).items():
            components.setdefault(name, schema)
        found = recorded()
        for route, answers in ANSWERS.items():
            operation = spec["paths"][route]["post"]
            media = operation["requestBody"]["content"]["application/json"]
            media["examples"] = REQUESTS[media["schema"]["$ref"].rsplit("/", 1)[-1]]
            media = operation["responses"]["200"]["content"]["application/json"]
            media["examples"] = {
                name: {"summary": summary, "value": found[key]}
                for name, (summary, key) in answers.items()
            }
        for path in spec.get("paths", {}).values():
            for operation in path.values():
                for status, response in operation.get("responses", {}).items():
                    media = response.get("content", {}).get("application/json")
                    if media is None or not status.isdigit() or int(status) < 400:
                        continue
                    examples = error_examples(int(status))
                    if examples:
                        media.setdefault("examples", examples)
        app.openapi_schema = spec
        return spec

    app.openapi = openapi  # type: ignore[method-assign]
