"""Admin: the bearer token, rebuilds as separate processes, one at a time, cancel, builds that
crash or are killed, jobs that died while no server watched, rollback, and the first start."""

from __future__ import annotations

import os
import signal
from datetime import timedelta
from typing import Any

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.store import db, repository
from service.store.models import JobState, utcnow
from tests.api.conftest import TOKEN, make_settings, serve, wait_for
from tests.api.minibuild import HAND, REBUILD

QUERY = {"height": 0.03, "width": 0.04}
ADMIN_CALLS = [
    ("post", "/admin/rebuild"),
    ("get", "/admin/jobs/abc"),
    ("post", "/admin/jobs/abc/cancel"),
    ("post", "/admin/tables/1/activate"),
]


def job(client: TestClient, admin: dict[str, str], job_id: str) -> dict[str, Any]:
    r = client.get(f"/admin/jobs/{job_id}", headers=admin)
    assert r.status_code == 200, r.text
    return r.json()  # type: ignore[no-any-return]


def wait_state(
    client: TestClient, admin: dict[str, str], job_id: str, *states: str, timeout: float = 30
) -> dict[str, Any]:
    return wait_for(  # type: ignore[no-any-return]
        lambda: (j := job(client, admin, job_id))["state"] in states and j, timeout=timeout
    )


def wait_building(client: TestClient, admin: dict[str, str], job_id: str) -> dict[str, Any]:
    """The job once its (hanging) builder has created the table set it writes."""
    return wait_for(  # type: ignore[no-any-return]
        lambda: (j := job(client, admin, job_id))["table_set_version"] is not None and j
    )


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def served_version(client: TestClient) -> int:
    r = client.post("/grasp", json=QUERY)
    assert r.status_code == 200, r.text
    return r.json()["table_version"]  # type: ignore[no-any-return]


# --- the token ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("method", "path"), ADMIN_CALLS)
def test_admin_needs_the_right_token(shared_client: TestClient, method: str, path: str) -> None:
    call = getattr(shared_client, method)
    for headers in ({}, {"Authorization": "Bearer nope"}, {"Authorization": f"Basic {TOKEN}"},
                    {"Authorization": f"Bearer {TOKEN}x"}):  # fmt: skip
        r = call(path, headers=headers)
        assert r.status_code == 401, (headers, r.text)
        assert r.json()["error"] == "unauthorized"
        assert r.headers["www-authenticate"] == "Bearer"
    r = call(path, headers={"Authorization": f"Bearer {TOKEN}"})
    assert r.status_code not in (401, 403), r.text  # past the check: 404/409/202/200


@pytest.mark.parametrize(("method", "path"), ADMIN_CALLS)
def test_admin_disabled_without_a_configured_token(seeded_url: str, method: str, path: str) -> None:
    with serve(make_settings(seeded_url, admin_token="")) as client:
        for headers in ({}, {"Authorization": f"Bearer {TOKEN}"}):
            r = getattr(client, method)(path, headers=headers)
            assert r.status_code == 403
            assert r.json()["error"] == "admin_disabled"
            assert "GRASP_ADMIN_TOKEN" in r.json()["message"]


# --- builds ------------------------------------------------------------------------------------


def test_rebuild_publishes_a_new_version_and_rollback_restores_the_old(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
    assert served_version(client) == 1
    r = client.post("/admin/rebuild", json=REBUILD, headers=admin)
    assert r.status_code == 202, r.text
    started = r.json()
    assert started["state"] in ("queued", "running") and started["params"]["resolution"] == 0.01
    done = wait_state(client, admin, started["id"], "succeeded", "failed")
    assert done["state"] == "succeeded", done
    assert done["progress"] == 1.0 and done["table_set_version"] == 2
    wait_for(lambda: served_version(client) == 2)
    tables = {t["version"]: t for t in client.get("/tables").json()}
    assert tables[2]["active"] and not tables[1]["active"]
    assert tables[2]["job_id"] == started["id"]
    # Counted once the server has reaped the finished builder process.
    wait_for(lambda: 'grasp_build_jobs_total{state="succeeded"} 1.0' in client.get("/metrics").text)
    metrics = client.get("/metrics").text
    assert 'grasp_active_table_version{grasp_type="planar",hand="allegro_right"} 2.0' in metrics
    assert 'grasp_build_duration_seconds_count{state="succeeded"} 1.0' in metrics
    (total,) = [x for x in metrics.splitlines() if x.startswith("grasp_build_duration_seconds_sum")]
    assert 0 < float(total.split()[-1]) < 600

    r = client.post("/admin/tables/1/activate", headers=admin)
    assert r.status_code == 200, r.text
    assert r.json() == {"hand": HAND, "version": 1, "previous_version": 2}
    assert served_version(client) == 1  # at once, not at the next poll
    assert client.get("/tables/1").json()["active"]


def test_one_build_at_a_time_and_cancel(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "hang")
    first = client.post("/admin/rebuild", headers=admin).json()
    building = wait_building(client, admin, first["id"])["table_set_version"]
    second = client.post("/admin/rebuild", headers=admin)
    assert second.status_code == 409
    assert second.json()["error"] == "build_running" and first["id"] in second.json()["message"]
    assert client.get(f"/tables/{building}").json()["status"] == "building"
    # A set still building cannot be served.
    r = client.post(f"/admin/tables/{building}/activate", headers=admin)
    assert r.status_code == 409 and r.json()["error"] == "conflict"

    r = client.post(f"/admin/jobs/{first['id']}/cancel", headers=admin)
    assert r.status_code == 202
    assert r.json()["state"] == "cancelled"  # at once, before the builder has even stopped
    assert r.json()["error"] == "cancelled through the API"
    assert client.get(f"/tables/{building}").json()["status"] == "cancelled"
    r = client.post(f"/admin/jobs/{first['id']}/cancel", headers=admin)
    assert r.status_code == 409, r.text
    assert r.json()["message"] == f"build job {first['id']!r} has already been cancelled"
    assert served_version(client) == 1
    # The builder's own SIGTERM handler cannot overwrite the end state, and the counter
    # follows it once the process is reaped.
    wait_for(lambda: 'grasp_build_jobs_total{state="cancelled"} 1.0' in client.get("/metrics").text)
    assert job(client, admin, first["id"])["state"] == "cancelled"
    assert 'state="failed"' not in client.get("/metrics").text
    # The slot is free again.
    third = client.post("/admin/rebuild", headers=admin)
    assert third.status_code == 202


def test_cancel_kills_a_build_that_ignores_sigterm(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "ignore_term")
    started = client.post("/admin/rebuild", headers=admin).json()
    wait_state(client, admin, started["id"], "running")
    r = client.post(f"/admin/jobs/{started['id']}/cancel", headers=admin)
    assert r.json()["state"] == "cancelled"
    # gone after the 1 s grace period and SIGKILL (reaped by the server, so not a zombie)
    wait_for(lambda: not _alive(started["pid"]), timeout=30)
    assert job(client, admin, started["id"])["state"] == "cancelled"


def test_build_killed_with_sigkill_leaves_the_served_set_and_fails(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "hang")
    started = client.post("/admin/rebuild", headers=admin).json()
    running = wait_building(client, admin, started["id"])
    assert running["state"] == "running"
    os.kill(running["pid"], signal.SIGKILL)
    ended = wait_state(client, admin, started["id"], "failed")
    assert "SIGKILL" in ended["error"]
    assert served_version(client) == 1
    version = ended["table_set_version"]
    wait_for(lambda: client.get(f"/tables/{version}").json()["status"] == "failed")
    wait_for(lambda: 'grasp_build_jobs_total{state="failed"} 1.0' in client.get("/metrics").text)


def test_build_that_crashes_ends_failed(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "crash")
    started = client.post("/admin/rebuild", headers=admin).json()
    ended = wait_state(client, admin, started["id"], "failed")
    assert "exited with code 3" in ended["error"]
    assert served_version(client) == 1


def test_missing_builder_ends_failed(seeded_url: str, admin: dict[str, str]) -> None:
    settings = make_settings(seeded_url, build_command=["/nonexistent/builder"])
    with serve(settings) as client:
        r = client.post("/admin/rebuild", headers=admin)
        assert r.status_code == 202 and r.json()["state"] == "failed"
        assert "cannot start the builder" in r.json()["error"]
        assert client.post("/admin/rebuild", headers=admin).status_code == 202  # not blocked


def test_bad_rebuild_parameters(shared_client: TestClient, admin: dict[str, str]) -> None:
    for body, field in (
        ({"hand": "shadow"}, "hand"),
        ({"resolution": 0}, "resolution"),
        ({"height_min": 0.05, "height_max": 0.01}, "height_min"),
        ({"workers": 0}, "workers"),
        ({"colour": "red"}, "colour"),
        ({"resolution": 1e-320}, "resolution"),  # a grid of 1e319 samples: was a 500
        ({"height_max": 1e308}, "height_max"),
        ({"width_min": 0.01, "width_max": 1e308, "resolution": 1e-300}, "width_max"),
    ):
        r = shared_client.post("/admin/rebuild", json=body, headers=admin)
        assert r.status_code == 422, r.text
        assert r.json()["field"] == field
    r = shared_client.post("/admin/rebuild", json={"threshold": 1e308}, headers=admin)
    assert r.json()["error"] == "out_of_range", r.text
    assert r.json()["message"] == "threshold must be at most 1000 m, got 1e+308"
    r = shared_client.post("/admin/rebuild", json={"resolution": 1e-320}, headers=admin)
    assert "a grid of more than 1,000,000 samples" in r.json()["message"]


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b'{"resolution": }', "Expecting value at line 1 column 16"),
        (b'{\n  "resolution": 0.01,\n}', "Expecting property name enclosed in double quotes "
         "at line 3 column 1"),
    ],
)  # fmt: skip
def test_malformed_json_names_where(
    shared_client: TestClient, admin: dict[str, str], content: bytes, reason: str
) -> None:
    headers = {**admin, "Content-Type": "application/json"}
    r = shared_client.post("/admin/rebuild", content=content, headers=headers)
    assert r.status_code == 400, r.text
    assert r.json() == {
        "error": "invalid_json", "message": f"the body is not valid JSON: {reason}", "field": None
    }  # fmt: skip
    # As /grasp words its own (pydantic's parser): the reason, then where.
    r = shared_client.post("/grasp", content=b'{"height": }', headers=headers)
    assert r.json()["message"] == (
        "the body is not valid JSON: expected value at line 1 column 12"
    ), r.text


def test_cancelling_an_ended_job_says_how_it_ended(seeded_url: str, admin: dict[str, str]) -> None:
    factory = db.make_session_factory(db.make_engine(seeded_url))
    ended = {}
    for state in ("succeeded", "failed", "cancelled"):
        with factory.begin() as session:
            job_id = repository.create_job(session, HAND, {}).id
            assert repository.end_job(session, job_id, JobState(state), error="test")
        ended[state] = job_id
    with serve(make_settings(seeded_url), warm=False) as client:
        for state, said in (
            ("succeeded", "has already succeeded"),
            ("failed", "has already failed"),
            ("cancelled", "has already been cancelled"),
        ):
            r = client.post(f"/admin/jobs/{ended[state]}/cancel", headers=admin)
            assert r.status_code == 409, r.text
            assert r.json() == {
                "error": "conflict",
                "message": f"build job {ended[state]!r} {said}",
                "field": None,
            }


def test_activate_unknown_version_is_404(shared_client: TestClient, admin: dict[str, str]) -> None:
    r = shared_client.post("/admin/tables/999/activate", headers=admin)
    assert r.status_code == 404 and r.json()["error"] == "not_found"
    assert shared_client.get("/admin/jobs/nope", headers=admin).status_code == 404


# --- start-up ----------------------------------------------------------------------------------


def test_jobs_that_died_unwatched_are_failed_at_start_up(seeded_url: str) -> None:
    engine = db.make_engine(seeded_url)
    factory = db.make_session_factory(engine)
    with factory.begin() as session:
        dead = repository.create_job(session, HAND, {})
        repository.update_job(
            session, dead.id, state="running", pid=999_999,
            heartbeat_at=utcnow() - timedelta(minutes=5),
        )  # fmt: skip
    with serve(make_settings(seeded_url, job_stale_seconds=60)) as client:
        headers = {"Authorization": f"Bearer {TOKEN}"}
        state = client.get(f"/admin/jobs/{dead.id}", headers=headers).json()
        assert state["state"] == "failed" and "heartbeat" in state["error"]
        assert client.post("/admin/rebuild", headers=headers).status_code == 202
    engine.dispose()


def test_first_start_builds_and_answers_503_until_ready(
    empty_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
    monkeypatch.setenv("FAKE_BUILD_SECONDS", "5.0")  # long enough for the 503s below
    with serve(make_settings(empty_url, build_on_start=True, **_mini_defaults())) as client:
        r = client.get("/readyz")
        assert r.status_code == 503
        assert r.json()["error"] == "no_table" and "a build is running" in r.json()["message"]
        r = client.post("/grasp", json=QUERY)
        assert r.status_code == 503 and r.json()["error"] == "no_table"
        wait_for(lambda: client.get("/readyz").status_code == 200, timeout=60)
        assert client.get("/readyz").json() == {"status": "ready", "tables": {HAND: 1}}
        assert served_version(client) == 1


def test_no_table_and_no_build_says_how_to_build(empty_url: str) -> None:
    with serve(make_settings(empty_url)) as client:
        r = client.post("/grasp", json=QUERY)
        assert r.status_code == 503
        assert "POST /admin/rebuild" in r.json()["message"]
        # The optimal search needs no table.
        r = client.post("/grasp", json={**QUERY, "method": "optimal"})
        assert r.status_code == 200 and r.json()["table_version"] is None


def _mini_defaults() -> dict[str, Any]:
    return {"build_resolution": REBUILD["resolution"], "build_workers": 1}


def test_a_stopping_server_cancels_its_build(
    seeded_url: str, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "hang")
    with TestClient(create_app(make_settings(seeded_url))) as client:
        started = client.post("/admin/rebuild", headers=admin).json()
        building = wait_building(client, admin, started["id"])
        pid = building["pid"]
    # the lifespan has ended: the builder is gone and its job and set are ended
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)
    factory = db.make_session_factory(db.make_engine(seeded_url))
    with factory.begin() as session:
        ended = repository.get_job(session, started["id"])
        assert ended.state == "cancelled" and ended.error == "cancelled: the server stopped"
        version = building["table_set_version"]
        assert repository.get_table_set(session, version).status == "cancelled"


def test_rebuild_refuses_a_grid_too_large_to_build(
    client: TestClient, admin: dict[str, str]
) -> None:
    r = client.post("/admin/rebuild", headers=admin, json={"resolution": 1e-6})
    assert r.status_code == 422
    assert r.json()["field"] == "resolution" and "samples" in r.json()["message"]
