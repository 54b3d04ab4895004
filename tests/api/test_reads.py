"""Read endpoints (hands, URDF, table sets, regions, samples), operations, settings, logs."""

from __future__ import annotations

import json
import logging
import xml.etree.ElementTree as ET

import pytest
from fastapi.testclient import TestClient

from service.core.hand.mapping import hand_from_files
from service.core.hand.model import available_hands, load_hand
from service.core.hand.roles import FINGER_ROLES
from service.logs import JsonFormatter
from service.settings import Settings
from service.store.hands import shipped_hand_files
from tests.api.minibuild import HAND


def test_hands(shared_client: TestClient) -> None:
    model = load_hand(HAND)
    hands = {h["name"]: h for h in shared_client.get("/hands").json()}
    assert sorted(hands) == available_hands()  # every shipped hand is in every store
    summary = hands[HAND]
    assert summary["active_table_version"] == 1 and summary["shipped"] is True
    assert summary["joints"] == model.actuated_joint_names
    assert summary["root_link"] == model.root_link
    assert summary["fingertips"] == {
        role: {"link": model.tip(role).link, "radius": model.tip(role).radius}
        for role in FINGER_ROLES
    }
    assert all(h["active_table_version"] is None for name, h in hands.items() if name != HAND)
    detail = shared_client.get(f"/hands/{HAND}").json()
    assert detail["actuated_joints"] == model.actuated_joint_names
    assert detail["fingertips"] == summary["fingertips"] and "tip_radius" not in detail
    assert len(detail["joints"]) == len(model.joints)
    assert [f["role"] for f in detail["fingers"]] == [f.role for f in model.fingers]
    assert detail["reference_joint"] == model.reference_joint
    assert detail["shipped"] is True and detail["active_table_version"] == 1


@pytest.mark.parametrize("name", available_hands())
def test_urdf_and_mapping_are_the_shipped_files(shared_client: TestClient, name: str) -> None:
    files = shipped_hand_files(name)
    r = shared_client.get(f"/hands/{name}/urdf")
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("application/xml")
    assert r.text == files.urdf and ET.fromstring(r.text).get("name")
    m = shared_client.get(f"/hands/{name}/mapping")
    assert m.status_code == 200 and m.headers["content-type"].startswith("application/json")
    assert m.text == files.mapping
    # The two files make the model the server solves with.
    again = hand_from_files(r.text, m.text, urdf_file=files.urdf_file)
    assert again == load_hand(name)


def test_tables_and_regions(shared_client: TestClient) -> None:
    tables = shared_client.get("/tables").json()
    assert [(t["version"], t["active"], t["status"]) for t in tables] == [(1, True, "ready")]
    assert shared_client.get("/tables", params={"hand": "other"}).json() == []
    detail = shared_client.get("/tables/1").json()
    assert detail["grid"] == {"height": [0.01, 0.07, 0.01], "width": [0.02, 0.08, 0.01]}
    assert detail["n_samples"] == 49 and detail["domain"]["runs"]
    regions = shared_client.get("/tables/1/regions").json()
    assert len(regions) == detail["n_regions"] >= 2
    for region in regions:
        assert len(region["coef_x"]) == len(region["coef_y"]) == len(region["coef_z"]) == 6
        assert set(region["bounds"]) >= {"height", "width"}
    assert shared_client.get("/tables/2/regions").status_code == 404


def test_samples_are_paged_in_order(shared_client: TestClient) -> None:
    items = []
    offset = 0
    while True:
        page = shared_client.get("/tables/1/samples", params={"offset": offset, "limit": 20})
        assert page.status_code == 200
        body = page.json()
        assert body["total"] == 49 and body["limit"] == 20
        items += body["items"]
        offset += 20
        if offset >= body["total"]:
            break
    assert [(s["i"], s["j"]) for s in items] == [(i, j) for i in range(7) for j in range(7)]
    feasible = [s for s in items if s["feasible"]]
    joints = len(load_hand(HAND).actuated_joint_names)
    assert feasible and all(len(s["joints"]) == joints for s in feasible)
    assert all(len(s["reference_point"]) == 3 for s in feasible)
    past = shared_client.get("/tables/1/samples", params={"offset": 1000}).json()
    assert past["items"] == [] and past["total"] == 49
    r = shared_client.get("/tables/1/samples", params={"limit": 1001})  # server cap 1000
    assert r.status_code == 422 and r.json()["field"] == "limit"


def test_health_ready_and_metrics(shared_client: TestClient) -> None:
    assert shared_client.get("/healthz").json() == {"status": "ok"}
    assert shared_client.get("/readyz").json() == {"status": "ready", "tables": {HAND: 1}}
    shared_client.get("/tables/1")
    shared_client.get("/no/such/path")
    text = shared_client.get("/metrics").text
    assert 'grasp_http_requests_total{method="GET",route="/tables/{version}",status="200"}' in text
    assert 'route="unmatched",status="404"' in text  # unknown paths share one label
    assert (
        'grasp_http_request_duration_seconds_bucket{le="0.001",method="GET",route="/healthz"}'
        in text
    )
    assert 'grasp_active_table_version{grasp_type="planar",hand="allegro_right"} 1.0' in text


def test_grasp_latency_per_method(shared_client: TestClient) -> None:
    def count(route: str, method: str) -> float:
        text = shared_client.get("/metrics").text
        key = f'grasp_query_duration_seconds_count{{grasp_method="{method}",route="{route}"}}'
        found = [line for line in text.splitlines() if line.startswith(key)]
        return float(found[0].split()[-1]) if found else 0.0

    before = {m: count(r, m) for r, m in
              (("/grasp", "table"), ("/grasp", "optimal"), ("/grasp/batch", "batch"))}  # fmt: skip
    shared_client.post("/grasp", json={"height": 0.03, "width": 0.04})
    shared_client.post("/grasp", json={"height": 0.03, "width": 0.04, "method": "optimal"})
    shared_client.post("/grasp/batch", json={"items": [{"height": 0.03, "width": 0.04}]})
    assert count("/grasp", "table") == before["table"] + 1
    assert count("/grasp", "optimal") == before["optimal"] + 1
    assert count("/grasp/batch", "batch") == before["batch"] + 1


def test_openapi_documents_the_error_schema(shared_client: TestClient) -> None:
    spec = shared_client.get("/openapi.json").json()
    assert set(spec["components"]["schemas"]["ErrorBody"]["properties"]) >= {
        "error",
        "message",
        "field",
    }
    grasp = spec["paths"]["/grasp"]["post"]["responses"]
    for status in ("400", "422", "503"):
        ref = grasp[status]["content"]["application/json"]["schema"]["$ref"]
        assert ref.endswith("/ErrorBody")
    assert "HTTPValidationError" not in spec["components"]["schemas"]


def test_settings_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GRASP_DATABASE_URL", "sqlite:////tmp/x.db")
    monkeypatch.setenv("GRASP_WORKERS", "3")
    monkeypatch.setenv("GRASP_ADMIN_TOKEN", "  ")
    monkeypatch.setenv("GRASP_BUILD_COMMAND", '["builder", "--fast"]')
    monkeypatch.setenv("GRASP_BUILD_ON_START", "false")
    s = Settings()
    assert s.database_url == "sqlite:////tmp/x.db" and s.workers == 3
    assert s.admin_token is None and s.admin_token_bytes() is None  # blank: admin disabled
    assert s.build_command == ["builder", "--fast"] and s.build_on_start is False
    assert s.build_hands == [] and s.build_order() == [s.default_hand]
    monkeypatch.setenv("GRASP_ADMIN_TOKEN", "secret")
    assert Settings().admin_token_bytes() == b"secret"
    assert "secret" not in repr(Settings())


@pytest.mark.parametrize(
    ("value", "hands"),
    [
        ("allegro_right,leap_right", ["allegro_right", "leap_right"]),
        (" leap_right , allegro_left ,", ["leap_right", "allegro_left"]),
        ("leap_right,leap_right", ["leap_right"]),
        ('["leap_right", "my_hand"]', ["leap_right", "my_hand"]),
        ("", []),
    ],
)
def test_build_hands_from_the_environment(
    monkeypatch: pytest.MonkeyPatch, value: str, hands: list[str]
) -> None:
    monkeypatch.setenv("GRASP_BUILD_HANDS", value)
    monkeypatch.setenv("GRASP_DEFAULT_HAND", "leap_right")
    s = Settings()
    assert s.build_hands == hands
    # the default hand first, then the others, each once
    assert s.build_order() == ["leap_right", *(h for h in hands if h != "leap_right")]


def test_every_grasp_type_of_every_build_hand_is_planned_after_the_default_planar_set(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("GRASP_BUILD_HANDS", "leap_right")
    s = Settings()
    assert s.build_types == ["planar", "tripod", "pinch"]
    assert s.build_plan() == [
        ("allegro_right", "tripod"), ("allegro_right", "pinch"),
        ("leap_right", "planar"), ("leap_right", "tripod"), ("leap_right", "pinch"),
    ]  # fmt: skip
    monkeypatch.setenv("GRASP_BUILD_TYPES", "pinch,planar")
    assert Settings().build_plan() == [
        ("allegro_right", "pinch"), ("leap_right", "planar"), ("leap_right", "pinch"),
    ]  # fmt: skip
    monkeypatch.setenv("GRASP_BUILD_TYPES", "power")
    with pytest.raises(ValueError, match="build_types"):
        Settings()


def test_logs_are_json_lines() -> None:
    record = logging.LogRecord("service.jobs", logging.INFO, __file__, 1, "build %s", ("x",), None)
    record.job = "abc"
    line = json.loads(JsonFormatter().format(record))
    assert line["msg"] == "build x" and line["job"] == "abc" and line["level"] == "info"
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        import sys

        record.exc_info = sys.exc_info()
    assert "RuntimeError: boom" in json.loads(JsonFormatter().format(record))["exc"]
