"""The server's side of a build's life: the default build retried until ready, /readyz saying
why it is not, the watchdog, builds that publish without activating, the store URL kept off
command lines, kernels ready before /readyz, and table sets fitted for another hand model."""

from __future__ import annotations

import hashlib
import json
import threading
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

import service.api.state as state_mod
from service.api.autobuild import outlook, retry_delay
from service.settings import Settings
from service.store import db, repository
from service.store.models import BuildJob, utcnow
from tests.api.conftest import make_settings, serve, wait_for
from tests.api.minibuild import HAND, REBUILD
from tests.api.test_admin import QUERY, job, served_version, wait_state

MINI = {"build_resolution": REBUILD["resolution"], "build_workers": 1}


def _readyz(client: TestClient) -> tuple[int, dict[str, Any]]:
    r = client.get("/readyz")
    return r.status_code, r.json()


def test_a_failed_first_build_is_retried_and_readyz_says_why(
    empty_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "crash")
    settings = make_settings(empty_url, build_on_start=True, build_retry_seconds=1.0, **MINI)
    with serve(settings) as client:
        status, body = wait_for(
            lambda: (r := _readyz(client))[1].get("build", {}).get("state") == "failed" and r
        )
        assert status == 503 and body["error"] == "no_table"
        assert "exited with code 3" in body["build"]["error"]
        assert "exited with code 3" in body["message"] and "retried in" in body["message"]
        failures = client.app.state.grasp.outlook.failures  # more than 1 if the kernels were slow
        assert 0.0 <= body["retry_in_seconds"] <= retry_delay(settings, failures)
        first = body["build"]["id"]
        # The next attempt succeeds: ready with no one calling POST /admin/rebuild.
        monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
        wait_for(lambda: _readyz(client)[0] == 200, timeout=60)
        assert served_version(client) == 1
    with db.make_session_factory(db.make_engine(empty_url))() as session:
        jobs = repository.recent_jobs(session, HAND, 10)
    assert [j.state for j in jobs] == ["succeeded"] + ["failed"] * (len(jobs) - 1)
    assert first in {j.id for j in jobs[1:]}


def test_retries_stop_at_the_limit(empty_url: str, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "crash")
    settings = make_settings(
        empty_url, build_on_start=True, build_retry_seconds=0.2, build_retry_limit=1, **MINI
    )
    with serve(settings) as client:
        # the first build and its one retry fail; no third is planned
        wait_for(lambda: client.app.state.grasp.outlook.failures == 2)
        status, body = _readyz(client)
        assert status == 503 and body["retry_in_seconds"] is None
        assert "2 builds failed in a row" in body["message"]
        assert "POST /admin/rebuild" in body["message"]


def test_the_retry_schedule_doubles_up_to_its_cap() -> None:
    settings = Settings(build_retry_seconds=10, build_retry_max_seconds=60, build_retry_limit=5)
    assert [retry_delay(settings, n) for n in range(1, 6)] == [10, 20, 40, 60, 60]
    now = utcnow()

    def jobs(*states: str) -> list[BuildJob]:
        return [
            BuildJob(id=str(k), hand=HAND, state=s, params={}, finished_at=now)
            for k, s in enumerate(states)
        ]

    assert outlook(settings, jobs("failed", "failed", "succeeded")).retry_in(now) == 20
    assert outlook(settings, jobs("cancelled", "failed")).retry_at is None  # a person stopped it
    assert outlook(settings, jobs("running")).retry_at is None
    assert outlook(settings, jobs(*["failed"] * 6)).retry_at is None  # beyond the limit
    off = Settings(build_on_start=False)
    assert outlook(off, jobs("failed")).retry_at is None


def test_a_silent_build_is_failed_by_the_watchdog_with_the_reason(
    admin: dict[str, str], monkeypatch: pytest.MonkeyPatch, seeded_url: str
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "silent")
    with serve(make_settings(seeded_url, job_stale_seconds=1.0)) as c:
        started = c.post("/admin/rebuild", headers=admin).json()
        ended = wait_state(c, admin, started["id"], "failed", "cancelled", "succeeded")
        assert ended["state"] == "failed" and "no heartbeat" in ended["error"]


def test_the_store_url_reaches_the_builder_in_its_environment_only(
    admin: dict[str, str], monkeypatch: pytest.MonkeyPatch, seeded_url: str
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "hang")
    with serve(make_settings(seeded_url)) as client:
        started = client.post("/admin/rebuild", headers=admin).json()
        pid = wait_state(client, admin, started["id"], "running")["pid"]
        command = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        environment = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
    database = Path(seeded_url.removeprefix("sqlite:///")).name.encode()
    assert not any(database in part for part in command), command
    assert f"GRASP_DATABASE_URL={seeded_url}".encode() in environment
    assert b"--database-url" not in command


def test_a_rebuild_without_activation_keeps_serving_the_active_set(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
    r = client.post("/admin/rebuild", json={**REBUILD, "activate": False}, headers=admin)
    assert r.status_code == 202 and r.json()["params"]["activate"] is False
    done = wait_state(client, admin, r.json()["id"], "succeeded", "failed")
    assert done["state"] == "succeeded", done
    assert done["message"] == "published table set 2 (not activated)"
    assert client.get("/tables/2").json()["status"] == "ready"
    assert not client.get("/tables/2").json()["active"]
    assert served_version(client) == 1
    assert client.post("/admin/tables/2/activate", headers=admin).status_code == 200
    assert served_version(client) == 2


def test_readyz_and_grasp_wait_for_the_kernels(
    seeded_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    release = threading.Event()
    real = state_mod.warm_kernels

    def slow_warm(hand: str) -> float:
        release.wait(60)
        return real(hand)

    monkeypatch.setattr(state_mod, "warm_kernels", slow_warm)
    monkeypatch.setattr(state_mod, "is_warm", lambda hand: False)  # as in a new process
    with serve(make_settings(seeded_url, kernel_wait_seconds=0), warm=False) as client:
        status, body = _readyz(client)
        assert status == 503 and body["error"] == "warming_up"
        assert "compiled kernels" in body["message"]
        r = client.post("/grasp", json=QUERY)
        assert r.status_code == 503 and r.json()["error"] == "warming_up"
        assert r.headers["retry-after"] == "5"
        assert client.post("/grasp/batch", json={"items": [QUERY]}).status_code == 503
        assert client.get("/healthz").status_code == 200  # alive all along
        release.set()
        wait_for(lambda: _readyz(client)[0] == 200)
        assert served_version(client) == 1
        metrics = client.get("/metrics").text
        (line,) = [m for m in metrics.splitlines() if m.startswith("grasp_kernel_warmup_seconds")]
        assert float(line.split()[1]) > 0.0


# --- the hand model a set was built with ---------------------------------------------------


def _rewrite_model(url: str, version: int) -> None:
    """Make set ``version`` look as if built with another model of its hand."""
    engine = db.make_engine(url)
    with db.make_session_factory(engine).begin() as session:
        table_set = repository.get_table_set(session, version)
        model = json.loads(table_set.hand_model or "{}")
        model["fingers"][0]["tip"]["radius"] += 0.001
        table_set.hand_model = json.dumps(model)
        table_set.hand_sha256 = hashlib.sha256(table_set.hand_model.encode()).hexdigest()
    engine.dispose()


def test_a_set_fitted_for_another_hand_model_is_not_served(seeded_url: str) -> None:
    _rewrite_model(seeded_url, 1)
    with serve(make_settings(seeded_url)) as client:
        status, body = _readyz(client)
        assert status == 503 and body["error"] == "no_table"
        assert "table set 1 cannot be served" in body["message"]
        assert "another 'allegro_right' model" in body["message"]
        r = client.post("/grasp", json=QUERY)
        assert r.status_code == 503 and "another 'allegro_right' model" in r.json()["message"]


def test_activating_a_set_of_another_hand_model_is_refused(
    client: TestClient, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch, seeded_url: str
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "succeed")
    r = client.post("/admin/rebuild", json={**REBUILD, "activate": False}, headers=admin)
    wait_state(client, admin, r.json()["id"], "succeeded")
    _rewrite_model(seeded_url, 2)
    r = client.post("/admin/tables/2/activate", headers=admin)
    assert r.status_code == 409 and r.json()["error"] == "conflict"
    assert "another 'allegro_right' model" in r.json()["message"]
    assert served_version(client) == 1
    assert job(client, admin, client.get("/tables/2").json()["job_id"])["state"] == "succeeded"
