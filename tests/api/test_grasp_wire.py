"""The grasp routes' shared wire helpers (``service.api.body``): both read their body through
one parser, so they refuse a bad envelope alike, and both write their answer by orjson, in the
bytes their schema's serialiser writes (what FastAPI's ``response_model`` wrote); every route
takes the app state through ``deps.StateDep``."""

from __future__ import annotations

import ast
import inspect
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from pydantic import TypeAdapter
from scipy.spatial.transform import Rotation

from service.api import deps
from service.api.schemas import BoxGraspResponse
from service.api.wire import ANSWER

ROUTERS = Path(deps.__file__).with_name("routers")
BOX_ANSWER: TypeAdapter[BoxGraspResponse] = TypeAdapter(BoxGraspResponse)
JSON = {"Content-Type": "application/json"}


def _random_box(rng: np.random.Generator) -> dict[str, Any]:
    return {
        "size": rng.uniform(0.02, 0.12, 3).tolist(),
        "pose": {
            "position": rng.uniform(-0.5, 0.5, 3).tolist(),
            "orientation": Rotation.random(random_state=rng).as_quat().tolist(),
        },
    }


def test_box_answers_are_the_schemas_bytes(shared_client: TestClient) -> None:
    rng = np.random.default_rng(23)
    answered = 0
    for n in range(12):
        body: dict[str, Any] = {"box": _random_box(rng), "max_candidates": 24}
        if n % 2:
            body["support"] = {"normal": [0.0, 0.0, 1.0], "offset": -1.0}
        r = shared_client.post("/grasp/box", json=body)
        if r.status_code == 422:
            continue
        assert r.status_code == 200, r.text
        assert r.headers["content-type"] == "application/json"
        value = BOX_ANSWER.validate_json(r.content, strict=True)
        assert BOX_ANSWER.dump_json(value) == r.content
        answered += 1
    assert answered >= 3


def test_grasp_answers_are_the_schemas_bytes(shared_client: TestClient) -> None:
    for h, w in ((0.02, 0.04), (0.03, 0.05), (0.05, 0.06)):
        r = shared_client.post("/grasp", json={"height": h, "width": w})
        assert r.status_code == 200, r.text
        assert ANSWER.dump_json(ANSWER.validate_json(r.content, strict=True)) == r.content


@pytest.mark.parametrize(
    ("content", "headers"),
    [
        (b"", JSON),
        (b"{not json", JSON),
        (b'{"box": ', JSON),
        (b"\xff\xfe\x00", JSON),
        (b"[]", JSON),
        (b"3", JSON),
        (b'{"box": 1}', {}),
        (b'{"box": 1}', {"Content-Type": "text/plain"}),
    ],
    ids=["empty", "garbage", "truncated", "binary", "array", "number", "no type", "text"],
)
def test_both_grasp_routes_refuse_a_bad_envelope_alike(
    shared_client: TestClient, content: bytes, headers: dict[str, str]
) -> None:
    one = shared_client.post("/grasp", content=content, headers=headers)
    box = shared_client.post("/grasp/box", content=content, headers=headers)
    assert one.status_code in (400, 422), one.text
    assert (box.status_code, box.json()) == (one.status_code, one.json())


def test_every_route_takes_its_state_through_the_dependency() -> None:
    # a coroutine: FastAPI calls it on the loop, a plain function would hop to a thread
    assert inspect.iscoroutinefunction(deps.get_state)
    for path in sorted(ROUTERS.glob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        reads = [
            node.lineno
            for node in ast.walk(tree)
            if isinstance(node, ast.Attribute) and node.attr == "state"
        ]
        assert not reads, f"{path.name} reads the app state at lines {reads}: use StateDep"


def test_box_body_problems_still_name_the_field(shared_client: TestClient) -> None:
    box = _random_box(np.random.default_rng(1))
    body = json.dumps({"box": {**box, "size": [0.05, float("nan"), 0.06]}}, allow_nan=True)
    r = shared_client.post("/grasp/box", content=body, headers=JSON)
    assert r.status_code == 422 and r.json()["field"] == "box.size", r.json()
    assert r.json()["error"] == "invalid_value"
