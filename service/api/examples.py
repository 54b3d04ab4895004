"""OpenAPI for the routes that read their own body: the request schemas and examples.

Request examples are inputs, written here. Answer examples are real answers of the default
build (the paper's 1 mm grid, table set 1), recorded in ``openapi_examples.json`` by
``python -m service.api.examples DATABASE_URL`` (a test checks they still fit the schemas).
"""

from __future__ import annotations

import json
import sys
from functools import lru_cache
from importlib import resources
from typing import Any

from fastapi import FastAPI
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


def install_openapi(app: FastAPI, body_models: list[type[BaseModel]]) -> None:
    """Generate the app's OpenAPI with ``body_models`` among its components (FastAPI only
    adds the models of parameters it parses itself) and the recorded error examples."""

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is not None:
            return app.openapi_schema
        spec = get_openapi(
            title=app.title,
            version=app.version,
            description=app.description,
            routes=app.routes,
        )
        _, defs = models_json_schema([(m, "validation") for m in body_models], ref_template=REF)
        components = spec.setdefault("components", {}).setdefault("schemas", {})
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


def record(url: str) -> dict[str, Any]:
    """Answers and errors of the service on the store at ``url`` (its default hand active)."""
    import tempfile
    import time

    from fastapi.testclient import TestClient

    from service.api.app import create_app
    from service.settings import Settings

    app = create_app(Settings(database_url=url, build_on_start=False))
    errors: dict[str, Any] = {}
    with TestClient(app) as client:
        ask = client.post
        while ask("/grasp", json={"height": 0.05, "width": 0.06}).status_code == 503:
            time.sleep(0.5)
        answer = ask("/grasp", json=REQUESTS["GraspRequest"]["table"]["value"]).json()
        batch = ask("/grasp/batch", json=REQUESTS["GraspBatchRequest"]["three"]["value"]).json()
        for body in (
            {"height": -0.01, "width": 0.06},
            {"width": 0.06},
            {"height": 0.3, "width": 0.06},
            {"height": 0.2, "width": 0.2},
            {"height": 0.05, "width": 0.06, "hand": "shadow_hand"},
        ):
            r = ask("/grasp", json=body)
            errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
        r = ask("/grasp", content=b"{height: 1}", headers={"Content-Type": "application/json"})
        errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
    with tempfile.TemporaryDirectory() as empty:  # a store without tables: no_table
        app = create_app(Settings(database_url=f"sqlite:///{empty}/x.db", build_on_start=False))
        with TestClient(app) as client:
            r = client.post("/grasp", json={"height": 0.05, "width": 0.06})
            errors.setdefault(r.json()["error"], {"status": r.status_code, "body": r.json()})
    return {"answer": answer, "batch": batch, "errors": errors}


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python -m service.api.examples DATABASE_URL", file=sys.stderr)
        return 2
    target = resources.files("service.api").joinpath(EXAMPLES_FILE)
    with resources.as_file(target) as path:
        path.write_text(json.dumps(record(argv[0]), indent=1) + "\n")
        print(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
