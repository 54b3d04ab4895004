"""The bad-input matrix: every malformed request is a 4xx in the error schema naming the
field and the reason, never a 5xx."""

from __future__ import annotations

import json
from typing import Any

import pytest
from fastapi.testclient import TestClient

GOOD = {"height": 0.02, "width": 0.04}
POSE = {"position": [0.0, 0.0, 0.5], "orientation": [0.0, 0.0, 0.0, 1.0]}


def with_(**changes: Any) -> dict[str, Any]:
    body = dict(GOOD)
    for key, value in changes.items():
        if value is ...:
            body.pop(key)
        else:
            body[key] = value
    return body


# (body, status, error code, field, words the message must contain)
CASES: list[tuple[str, Any, int, str, str | None, str]] = [
    ("missing height", with_(height=...), 422, "missing", "height", "required"),
    ("missing width", with_(width=...), 422, "missing", "width", "required"),
    ("empty object", {}, 422, "missing", "height", "required"),
    ("string height", with_(height="0.02"), 422, "invalid_value", "height", "number"),
    ("string width", with_(width="wide"), 422, "invalid_value", "width", "number"),
    ("null height", with_(height=None), 422, "invalid_value", "height", "null"),
    ("bool width", with_(width=True), 422, "invalid_value", "width", "number"),
    ("array height", with_(height=[0.02]), 422, "invalid_value", "height", "number"),
    ("NaN height", with_(height=float("nan")), 422, "invalid_value", "height", "NaN"),
    ("inf width", with_(width=float("inf")), 422, "invalid_value", "width", "Infinity"),
    ("-inf height", with_(height=float("-inf")), 422, "invalid_value", "height", "finite"),
    ("negative height", with_(height=-0.02), 422, "invalid_value", "height", "> 0"),
    ("negative width", with_(width=-1), 422, "invalid_value", "width", "> 0"),
    ("zero height", with_(height=0), 422, "invalid_value", "height", "> 0"),
    ("zero width", with_(width=0.0), 422, "invalid_value", "width", "> 0"),
    ("huge height", with_(height=1e300), 422, "out_of_range", "height", "grid"),
    ("huge integer", with_(width=10**400), 422, "invalid_value", "width", "digits"),
    ("beyond grid height", with_(height=0.071), 422, "out_of_range", "height", "0.07 m"),
    ("beyond grid width", with_(width=0.0199), 422, "out_of_range", "width", "0.02 m"),
    ("tiny width", with_(width=1e-300), 422, "out_of_range", "width", "grid"),
    ("unknown hand", with_(hand="shadow_left"), 422, "unknown_hand", "hand", "allegro_right"),
    ("empty hand", with_(hand=""), 422, "invalid_value", "hand", "hand"),
    ("numeric hand", with_(hand=3), 422, "invalid_value", "hand", "string"),
    ("unknown method", with_(method="fast"), 422, "invalid_value", "method", "'table'"),
    ("unknown field", with_(heigth=0.02), 422, "invalid_value", "heigth", "not a known"),
    ("pose not object", with_(object_pose=[1, 2]), 422, "invalid_value", "object_pose",
     "object"),
    ("pose missing orientation", with_(object_pose={"position": [0, 0, 0]}), 422, "missing",
     "object_pose.orientation", "required"),
    ("short position", with_(object_pose={**POSE, "position": [0, 0]}), 422, "invalid_value",
     "object_pose.position", "exactly 3"),
    ("long orientation", with_(object_pose={**POSE, "orientation": [0, 0, 0, 1, 0]}), 422,
     "invalid_value", "object_pose.orientation", "exactly 4"),
    ("zero quaternion", with_(object_pose={**POSE, "orientation": [0, 0, 0, 0]}), 422,
     "invalid_value", "object_pose.orientation", "unit quaternion"),
    ("non-unit quaternion", with_(object_pose={**POSE, "orientation": [0, 0, 0, 2]}), 422,
     "invalid_value", "object_pose.orientation", "norm is 2"),
    ("NaN in pose", with_(object_pose={**POSE, "position": [0, float("nan"), 0]}), 422,
     "invalid_value", "object_pose.position", "position[1]"),
    ("string in pose", with_(object_pose={**POSE, "orientation": [0, 0, "0", 1]}), 422,
     "invalid_value", "object_pose.orientation", "orientation[2]"),
    ("body is array", [GOOD], 422, "invalid_body", None, "JSON object"),
    ("body is number", 3, 422, "invalid_body", None, "JSON object"),
    ("ungraspable", with_(height=0.07, width=0.08), 422, "ungraspable", None, "feasible"),
    ("execution not object", with_(execution=1), 422, "invalid_value", "execution", "object"),
    ("negative clearance", with_(execution={"clearance": -0.01}), 422, "invalid_value",
     "execution.clearance", "> 0"),
    ("huge clearance", with_(execution={"clearance": 0.5}), 422, "invalid_value",
     "execution.clearance", "0.1"),
    ("zero force", with_(execution={"force": 0}), 422, "invalid_value", "execution.force",
     "> 0"),
    ("string force", with_(execution={"force": "2"}), 422, "invalid_value", "execution.force",
     "number"),
    ("NaN stiffness", with_(execution={"stiffness": float("nan")}), 422, "invalid_value",
     "execution.stiffness", "NaN"),
    ("huge stiffness", with_(execution={"stiffness": 1e6}), 422, "invalid_value",
     "execution.stiffness", "1000"),
    ("unknown execution field", with_(execution={"speed": 1}), 422, "invalid_value",
     "execution.speed", "not a known"),
]  # fmt: skip


def encode(body: Any) -> bytes:
    # allow_nan: send the NaN / Infinity literals Python's parser (and the server's) accept.
    return json.dumps(body, allow_nan=True).encode()


def check_error(r: Any, status: int, code: str, field: str | None, words: str) -> None:
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/json"
    body = r.json()
    assert set(body) <= {"error", "message", "field", "details"}
    assert body["error"] == code, body
    assert body["field"] == field, body
    assert words in body["message"], body
    assert "Traceback" not in r.text


@pytest.mark.parametrize(
    ("body", "status", "code", "field", "words"),
    [case[1:] for case in CASES],
    ids=[case[0] for case in CASES],
)
def test_bad_grasp_body(
    shared_client: TestClient, body: Any, status: int, code: str, field: str | None, words: str
) -> None:
    r = shared_client.post(
        "/grasp", content=encode(body), headers={"Content-Type": "application/json"}
    )
    check_error(r, status, code, field, words)


@pytest.mark.parametrize(
    ("content", "content_type", "words"),
    [
        (b"{not json", "application/json", "not valid JSON"),
        (b'{"height": 0.02, "width": ', "application/json", "not valid JSON"),
        (b"height=0.02&width=0.035", "application/x-www-form-urlencoded", "Content-Type"),
        (b"\xff\xfe\x00", "application/json", "not valid JSON"),
        (b"0.02 0.035", "text/plain", "Content-Type"),
    ],
    ids=["garbage", "truncated", "form", "binary", "text"],
)
def test_non_json_body_is_400(
    shared_client: TestClient, content: bytes, content_type: str, words: str
) -> None:
    r = shared_client.post("/grasp", content=content, headers={"Content-Type": content_type})
    check_error(r, 400, "invalid_json", None, words)


@pytest.mark.parametrize("path", ["/grasp", "/grasp/batch"])
def test_empty_body_is_named(shared_client: TestClient, path: str) -> None:
    r = shared_client.post(path, headers={"Content-Type": "application/json"})
    check_error(r, 422, "invalid_body", None, "required")


@pytest.mark.parametrize("path", ["/grasp", "/grasp/batch"])
def test_a_body_without_content_type_is_400(shared_client: TestClient, path: str) -> None:
    # As FastAPI's own body parsing answers its other routes: JSON must say it is JSON.
    body = b'{"height": 0.03, "width": 0.04}' if path == "/grasp" else b'{"items": []}'
    r = shared_client.post(path, content=body)
    check_error(r, 400, "invalid_json", None, "Content-Type")


def test_a_utf8_bom_is_accepted(shared_client: TestClient) -> None:
    r = shared_client.post(
        "/grasp",
        content=b'\xef\xbb\xbf{"height": 0.03, "width": 0.04}',
        headers={"Content-Type": "application/json"},
    )
    assert r.status_code == 200, r.text


def test_several_problems_are_all_listed(shared_client: TestClient) -> None:
    r = shared_client.post("/grasp", json={"height": -1, "width": "x"})
    check_error(r, 422, "invalid_value", "height", "and 1 more problem")
    fields = [d["field"] for d in r.json()["details"]]
    assert fields == ["height", "width"]


def test_bad_batch_envelopes(shared_client: TestClient) -> None:
    check_error(shared_client.post("/grasp/batch", json={}), 422, "missing", "items", "required")
    check_error(
        shared_client.post("/grasp/batch", json={"items": 3}), 422, "invalid_value", "items",
        "items",
    )  # fmt: skip
    check_error(
        shared_client.post("/grasp/batch", content=b"[", headers={"Content-Type":
                           "application/json"}), 400, "invalid_json", None, "JSON",
    )  # fmt: skip


def test_batch_item_with_nan_is_an_item_error(shared_client: TestClient) -> None:
    body = encode({"items": [{"height": float("nan"), "width": 0.035}, GOOD]})
    r = shared_client.post("/grasp/batch", content=body, headers={"Content-Type":
                           "application/json"})  # fmt: skip
    assert r.status_code == 200
    first, second = r.json()["results"]
    assert first["status"] == 422 and first["error"]["field"] == "height"
    assert "NaN" in first["error"]["message"]
    assert second["status"] == 200


@pytest.mark.parametrize(
    ("path", "status", "code"),
    [
        ("/nowhere", 404, "not_found"),
        ("/hands/shadow", 404, "unknown_hand"),
        ("/hands/shadow/urdf", 404, "unknown_hand"),
        ("/tables/999", 404, "not_found"),
        ("/tables/0", 422, "invalid_value"),
        ("/tables/abc", 422, "invalid_value"),
        ("/tables/99999999999999999999", 422, "invalid_value"),
        ("/tables/1/samples?limit=0", 422, "invalid_value"),
        ("/tables/1/samples?limit=100000", 422, "invalid_value"),
        ("/tables/1/samples?offset=-1", 422, "invalid_value"),
    ],
)
def test_bad_read_requests(shared_client: TestClient, path: str, status: int, code: str) -> None:
    r = shared_client.get(path)
    assert r.status_code == status, r.text
    assert r.json()["error"] == code


def test_wrong_method_is_405(shared_client: TestClient) -> None:
    r = shared_client.get("/grasp")
    assert r.status_code == 405 and r.json()["error"] == "method_not_allowed"
