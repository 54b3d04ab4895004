"""The bad-input matrix: every malformed request is a 4xx in the error schema naming the
field and the reason, never a 5xx."""

from __future__ import annotations

import asyncio
import json
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.body_limit import BodyLimitMiddleware
from service.settings import Settings
from tests.api.conftest import TOKEN, copy_store, make_settings, serve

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
    ("huge height", with_(height=1e300), 422, "out_of_range", "height", "at most 1000 m"),
    ("overflowing width", with_(width=1e308), 422, "out_of_range", "width", "got 1e+308"),
    ("beyond the grid, within bounds", with_(height=999.0), 422, "out_of_range", "height",
     "grid"),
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


# --- sizes that would overflow ----------------------------------------------------------------


@pytest.mark.parametrize("method", ["table", "optimal"])
def test_overflowing_sizes_are_out_of_range_without_a_warning(
    shared_client: TestClient, method: str
) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning in the route would be a 500
        for field in ("height", "width"):
            r = shared_client.post("/grasp", json=with_(**{field: 1e308}, method=method))
            check_error(r, 422, "out_of_range", field, f"{field} must be at most 1000 m")
        r = shared_client.post("/grasp/batch", json={"items": [with_(height=1e308)]})
    assert r.status_code == 200, r.text
    (result,) = r.json()["results"]
    assert result["status"] == 422 and result["error"]["error"] == "out_of_range"
    assert result["error"]["field"] == "height"


# --- a bounded body ---------------------------------------------------------------------------

LIMIT = 400  # bytes: a /grasp body fits, a batch of a few items does not
JSON_TYPE = {"Content-Type": "application/json"}


def padded(body: Any, size: int) -> bytes:
    """``body`` as JSON of exactly ``size`` bytes (trailing spaces are valid JSON)."""
    data = json.dumps(body).encode()
    assert len(data) <= size
    return data + b" " * (size - len(data))


@pytest.fixture(scope="module")
def limited_client(
    seeded_template: Path, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[TestClient]:
    url = copy_store(seeded_template, tmp_path_factory.mktemp("limited") / "grasp.db")
    with serve(make_settings(url, max_body_bytes=LIMIT)) as c:
        yield c


def _refused_requests(client: TestClient) -> float:
    """How many requests /metrics counts as refused before routing (413, route unmatched)."""
    for line in client.get("/metrics").text.splitlines():
        if line.startswith('grasp_http_requests_total{method="POST",route="unmatched",'
                           'status="413"}'):  # fmt: skip
            return float(line.split()[-1])
    return 0.0


def test_a_body_one_byte_over_the_limit_is_413_before_any_route_runs(
    limited_client: TestClient,
) -> None:
    c = limited_client
    r = c.post("/grasp", content=padded(GOOD, LIMIT), headers=JSON_TYPE)
    assert r.status_code == 200, r.text  # exactly the limit is taken
    before = _refused_requests(c)
    admin = {**JSON_TYPE, "Authorization": f"Bearer {TOKEN}"}
    for path, body, headers in (
        ("/grasp", GOOD, JSON_TYPE),
        ("/grasp/batch", {"items": [GOOD]}, JSON_TYPE),
        ("/grasp/box", {"box": {"size": [0.03, 0.1, 0.16], "pose": POSE}}, JSON_TYPE),
        ("/admin/rebuild", {"resolution": 0.01}, admin),  # would start a build
        ("/hands/allegro_right/forward_kinematics", {}, JSON_TYPE),
    ):
        r = c.post(path, content=padded(body, LIMIT + 1), headers=headers)
        assert r.status_code == 413, (path, r.text)
        assert r.json() == {
            "error": "body_too_large",
            "message": f"the body is {LIMIT + 1:,} bytes; this server takes at most "
            f"{LIMIT:,} (GRASP_MAX_BODY_BYTES)",
            "field": None,
        }
    # Refused before routing (the metrics' route is the router's: unmatched), so no route ran:
    # no build was started either.
    assert _refused_requests(c) == before + 5
    assert c.app.state.grasp.runner.children() == []
    assert c.get("/healthz").status_code == 200


def test_a_chunked_body_over_the_limit_is_413(limited_client: TestClient) -> None:
    def chunks(data: bytes) -> Iterator[bytes]:  # no Content-Length: Transfer-Encoding chunked
        yield from (data[k : k + 64] for k in range(0, len(data), 64))

    r = limited_client.post("/grasp", content=chunks(padded(GOOD, LIMIT)), headers=JSON_TYPE)
    assert r.status_code == 200, r.text  # read here, then handed to the route as it came
    assert r.json()["height"] == GOOD["height"]
    r = limited_client.post("/grasp", content=chunks(padded(GOOD, LIMIT + 1)), headers=JSON_TYPE)
    assert r.status_code == 413, r.text
    assert r.json()["error"] == "body_too_large" and r.json()["field"] is None
    assert "at least 401 bytes" in r.json()["message"]


def _run_asgi(middleware: BodyLimitMiddleware, headers: list[tuple[bytes, bytes]],
              chunks: list[bytes]) -> tuple[int, list[dict[str, Any]]]:  # fmt: skip
    """Call ``middleware`` with a request streaming ``chunks``; how many were read, and what
    it sent."""
    read = 0
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        nonlocal read
        read += 1
        return {"type": "http.request", "body": chunks[read - 1], "more_body": read < len(chunks)}

    async def send(message: Any) -> None:
        sent.append(message)

    scope = {"type": "http", "method": "POST", "path": "/grasp", "headers": headers}
    asyncio.run(middleware(scope, receive, send))  # type: ignore[arg-type]
    return read, sent


def test_the_limit_reads_no_more_of_a_body_than_it_must() -> None:
    async def app(scope: Any, receive: Any, send: Any) -> None:
        raise AssertionError("the app ran")

    limit = BodyLimitMiddleware(app, max_bytes=1000)
    chunks = [b"x" * 100] * 50  # 5,000 bytes in 50 chunks
    read, sent = _run_asgi(limit, [(b"content-length", b"5000")], chunks)
    assert read == 0 and sent[0]["status"] == 413  # refused unread
    read, sent = _run_asgi(limit, [(b"transfer-encoding", b"chunked")], chunks)
    assert read == 11 and sent[0]["status"] == 413  # stopped at the chunk that passed 1,000
    assert json.loads(sent[1]["body"])["error"] == "body_too_large"


def test_the_default_limit_fits_the_largest_batch() -> None:
    """The reasoning of ``Settings.max_body_bytes``'s default: ``batch_limit`` of the longest
    realistic item, pretty-printed, fit with room to spare."""
    number = -1.2345678901234567e-05  # the longest a float64 is written
    item = {
        "height": number, "width": number, "hand": "h" * 64, "method": "optimal",
        "object_pose": {"position": [number] * 3, "orientation": [number] * 4},
        "execution": {"clearance": number, "force": number, "stiffness": number},
    }  # fmt: skip
    fields = Settings.model_fields
    batch = {"items": [item] * fields["batch_limit"].default}
    largest = len(json.dumps(batch, indent=2))
    assert 2 * largest < fields["max_body_bytes"].default
