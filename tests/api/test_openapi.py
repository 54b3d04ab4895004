"""The OpenAPI document: bodies, examples that fit their schemas, error codes, statuses."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any, get_args

import pytest
from pydantic import TypeAdapter

from service.api.app import create_app
from service.api.errors import ErrorBody, ErrorCode
from service.api.schemas import GraspBatchRequest, GraspBatchResponse, GraspRequest
from service.api.wire import GraspAnswer
from tests.api.conftest import make_settings

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def spec() -> dict[str, Any]:
    return create_app(make_settings("sqlite://")).openapi()


def _operation(spec: dict[str, Any], path: str, method: str = "post") -> dict[str, Any]:
    operation: dict[str, Any] = spec["paths"][path][method]
    return operation


@pytest.mark.parametrize(
    ("path", "model"), [("/grasp", GraspRequest), ("/grasp/batch", GraspBatchRequest)]
)
def test_raw_body_routes_document_their_request_model(
    spec: dict[str, Any], path: str, model: Any
) -> None:
    body = _operation(spec, path)["requestBody"]["content"]["application/json"]
    assert body["schema"] == {"$ref": f"#/components/schemas/{model.__name__}"}
    assert model.__name__ in spec["components"]["schemas"]
    assert body["examples"]
    for example in body["examples"].values():
        model.model_validate(example["value"])  # every request example is a valid body


def test_answer_examples_fit_the_answer_schemas(spec: dict[str, Any]) -> None:
    grasp = _operation(spec, "/grasp")["responses"]["200"]["content"]["application/json"]
    assert grasp["schema"] == {"$ref": "#/components/schemas/GraspAnswer"}
    (answer,) = [e["value"] for e in grasp["examples"].values()]
    TypeAdapter(GraspAnswer).validate_python(answer, strict=True)
    assert (answer["height"], answer["width"]) == (0.05, 0.06) and answer["valid"]
    batch = _operation(spec, "/grasp/batch")["responses"]["200"]["content"]["application/json"]
    (result,) = [e["value"] for e in batch["examples"].values()]
    TypeAdapter(GraspBatchResponse).validate_python(result)
    assert [r["status"] for r in result["results"]] == [200, 200, 422]


def test_error_codes_are_an_enum_and_examples_fit(spec: dict[str, Any]) -> None:
    error = spec["components"]["schemas"]["ErrorBody"]["properties"]["error"]
    assert error["enum"] == list(get_args(ErrorCode))
    seen = set()
    for path in spec["paths"].values():
        for operation in path.values():
            for status, response in operation["responses"].items():
                media = response.get("content", {}).get("application/json", {})
                for example in media.get("examples", {}).values():
                    if int(status) >= 400:
                        body = ErrorBody.model_validate(example["value"])
                        seen.add((int(status), body.error))
    assert {(422, "ungraspable"), (422, "out_of_range"), (503, "no_table")} <= seen


@pytest.mark.parametrize(
    ("path", "method", "statuses"),
    [
        ("/grasp", "post", {"200", "400", "413", "422", "500", "503"}),
        ("/grasp/batch", "post", {"200", "400", "413", "422", "500", "503"}),
        ("/healthz", "get", {"200", "413", "500"}),
        ("/readyz", "get", {"200", "413", "500", "503"}),
        ("/admin/rebuild", "post", {"202", "400", "401", "403", "409", "413", "422", "500"}),
    ],
)
def test_routes_list_the_statuses_they_answer(
    spec: dict[str, Any], path: str, method: str, statuses: set[str]
) -> None:
    assert set(_operation(spec, path, method)["responses"]) == statuses


def test_the_app_and_its_openapi_build_without_a_warning() -> None:
    """Neither the app (every router, schema and TypeAdapter of the service) nor the builder's
    modules nor the OpenAPI document warn, pydantic's ``UnsupportedFieldAttributeWarning``
    (a ``Field()`` attribute in a place it has no effect) included. In a fresh interpreter:
    a module's schemas are built, and warn, once, when it is first imported."""
    code = "\n".join(
        [
            "import warnings",
            "warnings.simplefilter('error')",
            "import offline.cli",
            "from service.api.app import create_app",
            "from service.settings import Settings",
            "create_app(Settings(database_url='sqlite://')).openapi()",
        ]
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert done.stderr == ""
