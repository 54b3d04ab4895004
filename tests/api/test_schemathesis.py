"""Schemathesis against the app's own OpenAPI: no 5xx, every response within its schema.

Positive and negative examples for every operation, a bounded number each so the module stays
quick. Admin operations are called without a token (401, documented);
``positive_data_acceptance`` is off because schema-valid sizes may still be beyond the table's
grid or ungraspable, which the API answers with a documented 422; batches answer invalid items
one by one inside a 200, so their negative examples are not expected to be refused whole.
(Schemathesis' own pytest
plugin does not run under pytest 9, so each operation's strategy is driven by hypothesis.)
"""

from __future__ import annotations

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from schemathesis import GenerationMode
from schemathesis.checks import negative_data_rejection, positive_data_acceptance

from service.api.app import create_app
from tests.api.conftest import make_settings

EXAMPLES = 20  # per operation and mode: ~15 operations x 2 modes x 20 calls
SPEC = create_app(make_settings("sqlite://")).openapi()
OPERATIONS = [(method.upper(), path) for path, item in SPEC["paths"].items() for method in item]


def _can_be_wrong(method: str, path: str) -> bool:
    """Whether an operation has any input a negative example can break (not a free string)."""
    op = SPEC["paths"][path][method.lower()]
    free = {"type", "title", "description"}
    params = [p for p in op.get("parameters", []) if p["schema"].get("type") != "string"
              or set(p["schema"]) - free]  # fmt: skip
    return "requestBody" in op or bool(params)


CASES = [(m, p, GenerationMode.POSITIVE) for m, p in OPERATIONS] + [
    (m, p, GenerationMode.NEGATIVE) for m, p in OPERATIONS if _can_be_wrong(m, p)
]


@pytest.fixture(scope="module")
def api_schema(shared_client: TestClient) -> schemathesis.BaseSchema:
    # Schemathesis runs the app's lifespan once more, which replaces the app's state with a new
    # one; its kernels are ready at once (this process has warmed them).
    return schemathesis.openapi.from_asgi("/openapi.json", shared_client.app)


@pytest.mark.parametrize(
    ("method", "path", "mode"), CASES, ids=[f"{m}-{p}-{g.value}" for m, p, g in CASES]
)
def test_api_conforms_to_its_openapi(
    api_schema: schemathesis.BaseSchema, method: str, path: str, mode: GenerationMode
) -> None:
    operation = api_schema[path][method]
    excluded = [positive_data_acceptance]
    if path == "/grasp/batch":
        # An item that breaks GraspRequest is a per-item error in a 200 answer, by design.
        excluded.append(negative_data_rejection)

    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(
        max_examples=EXAMPLES,
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def run(case: schemathesis.Case) -> None:
        case.call_and_validate(excluded_checks=excluded)

    run()


def test_every_operation_is_covered() -> None:
    paths = {path for _, path in OPERATIONS}
    assert {"/grasp", "/grasp/batch", "/hands/{name}/urdf", "/tables/{version}/samples",
            "/admin/rebuild", "/readyz", "/metrics"} <= paths  # fmt: skip
