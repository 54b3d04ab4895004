"""Hands are the store's: imported ones are listed and served like shipped ones, a known hand
without a table set is 503 naming it, an unknown one 404/422, and GRASP_BUILD_HANDS builds."""

from __future__ import annotations

import dataclasses
import json
import time
from typing import Any

import pytest
from fastapi.testclient import TestClient

from offline.build import run_build
from service.core.hand.mapping import hand_from_files
from service.core.hand.model import HandModel, available_hands
from service.store import db, repository
from service.store.hands import shipped_hand_files
from tests.api import minibuild
from tests.api.conftest import make_settings, serve, wait_for

SHIPPED = minibuild.HAND
NAME = "test_hand"
QUERY = {"height": 0.03, "width": 0.04}


def renamed_files(radius: float | None = None) -> tuple[HandModel, str, str]:
    """A hand the service does not ship: the shipped Allegro's files under another name (and,
    given ``radius``, another thumb tip)."""
    files = shipped_hand_files(SHIPPED)
    data = json.loads(files.mapping)
    data["name"] = NAME
    if radius is not None:
        thumb = next(f for f in data["fingers"] if f["role"] == "thumb")
        centre = hand_from_files(files.urdf, files.mapping).tip("thumb").centre
        thumb["fingertip"].update(centre=list(centre), radius=radius)
    mapping = json.dumps(data, indent=2) + "\n"
    return hand_from_files(files.urdf, mapping, urdf_file=files.urdf_file), files.urdf, mapping


def import_hand(url: str, radius: float | None = None) -> tuple[HandModel, str, str]:
    model, urdf, mapping = renamed_files(radius)
    engine = db.make_engine(url)
    try:
        with db.make_session_factory(engine).begin() as session:
            repository.store_hand(session, NAME, model, urdf, mapping)
    finally:
        engine.dispose()
    return model, urdf, mapping


def hands(client: TestClient) -> dict[str, dict[str, Any]]:
    return {h["name"]: h for h in client.get("/hands").json()}


def test_an_imported_hand_is_listed_without_a_table(seeded_url: str) -> None:
    model, urdf, mapping = import_hand(seeded_url)
    with serve(make_settings(seeded_url)) as client:
        listed = hands(client)
        assert sorted(listed) == sorted([*available_hands(), NAME])
        mine = listed[NAME]
        assert mine["active_table_version"] is None and mine["shipped"] is False
        assert mine["joints"] == model.actuated_joint_names
        assert mine["fingertips"]["thumb"] == {
            "link": model.tip("thumb").link,
            "radius": model.tip("thumb").radius,
        }
        assert listed[SHIPPED]["active_table_version"] == 1
        detail = client.get(f"/hands/{NAME}").json()
        assert detail["name"] == NAME and detail["shipped"] is False
        assert client.get(f"/hands/{NAME}/urdf").text == urdf
        assert client.get(f"/hands/{NAME}/mapping").text == mapping


def test_a_hand_imported_while_serving_is_known_without_a_restart(seeded_url: str) -> None:
    with serve(make_settings(seeded_url)) as client:
        r = client.post("/grasp", json={**QUERY, "hand": NAME})
        assert r.status_code == 422 and r.json()["error"] == "unknown_hand"
        import_hand(seeded_url)
        assert NAME in hands(client)  # GET /hands reads the store's hands
        wait_for(lambda: client.post("/grasp", json={**QUERY, "hand": NAME}).status_code == 503)


def test_a_known_hand_without_a_table_is_503_naming_it(seeded_url: str) -> None:
    import_hand(seeded_url)
    with serve(make_settings(seeded_url)) as client:
        for hand in (NAME, "leap_right"):
            r = client.post("/grasp", json={**QUERY, "hand": hand})
            assert r.status_code == 503, r.text
            body = r.json()
            assert body["error"] == "no_table"
            assert f"no table set is active for hand {hand!r}" in body["message"]
            assert f"--hand {hand}" in body["message"]
        r = client.post("/grasp/batch", json={"items": [QUERY, {**QUERY, "hand": NAME}]})
        first, second = r.json()["results"]
        assert first["status"] == 200
        assert second["status"] == 503 and repr(NAME) in second["error"]["message"]
        assert client.get("/readyz").status_code == 200  # the default hand is served


def test_an_unknown_hand_is_named(shared_client: TestClient) -> None:
    r = shared_client.post("/grasp", json={**QUERY, "hand": "shadow_left"})
    assert r.status_code == 422 and r.json()["error"] == "unknown_hand"
    assert "'shadow_left'" in r.json()["message"] and SHIPPED in r.json()["message"]
    for path in ("/hands/shadow_left", "/hands/shadow_left/urdf", "/hands/shadow_left/mapping"):
        r = shared_client.get(path)
        assert r.status_code == 404 and r.json()["error"] == "unknown_hand"
        assert "'shadow_left'" in r.json()["message"]


def test_rebuild_takes_an_imported_hand_and_refuses_an_unknown_one(
    seeded_url: str, admin: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "crash")
    with serve(make_settings(seeded_url)) as client:
        import_hand(seeded_url)  # after the start: the rebuild reads the store's hands
        r = client.post("/admin/rebuild", json={"hand": NAME}, headers=admin)
        assert r.status_code == 202, r.text
        assert r.json()["hand"] == NAME
        wait_for(lambda: client.get(f"/admin/jobs/{r.json()['id']}", headers=admin)
                 .json()["state"] == "failed")  # fmt: skip
        r = client.post("/admin/rebuild", json={"hand": "nobody"}, headers=admin)
        assert r.status_code == 422 and r.json()["error"] == "unknown_hand"
        assert r.json()["field"] == "hand" and "'nobody'" in r.json()["message"]


def test_an_imported_hand_is_served_until_its_model_changes(seeded_url: str) -> None:
    model, _, _ = import_hand(seeded_url)
    params = dataclasses.replace(minibuild.build_params(), hand=NAME)
    version, _ = run_build(params, seeded_url)
    with serve(make_settings(seeded_url)) as client:
        r = client.post("/grasp", json={**QUERY, "hand": NAME})
        assert r.status_code == 200, r.text
        assert r.json()["table_version"] == version
        assert r.json()["joints"]["name"] == model.actuated_joint_names
        assert hands(client)[NAME]["active_table_version"] == version
        import_hand(seeded_url, radius=model.tip("thumb").radius + 0.001)  # replaced
        r = wait_for(
            lambda: (
                (r := client.post("/grasp", json={**QUERY, "hand": NAME})).status_code == 503 and r
            )
        )
        assert f"another '{NAME}' model" in r.json()["message"]
        assert hands(client)[NAME]["active_table_version"] is None
        assert client.post("/grasp", json=QUERY).status_code == 200  # the default still is


def test_build_hands_are_built_after_the_default_hand_once_each(
    empty_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("FAKE_BUILD_MODE", "crash")  # every build fails at once
    settings = make_settings(
        empty_url,
        build_on_start=True,
        build_retry_limit=0,
        build_hands=["leap_right", SHIPPED, "nobody", "allegro_left"],
    )
    with serve(settings, warm=False):
        engine = db.make_engine(empty_url)
        factory = db.make_session_factory(engine)

        def jobs() -> list[tuple[str, str]]:  # the server's poller starts them
            with factory() as session:
                rows = [
                    j
                    for hand in (SHIPPED, "leap_right", "allegro_left", "nobody")
                    for j in repository.recent_jobs(session, hand, 10)
                ]
            return [(j.hand, j.state) for j in sorted(rows, key=lambda j: j.created_at)]

        def three_ended() -> list[tuple[str, str]] | None:
            found = jobs()
            return found if len(found) == 3 and found[-1][1] == "failed" else None

        # three builder processes one after the other: each starts Python and the store
        done = wait_for(three_ended, timeout=90)
        assert [hand for hand, _ in done] == [SHIPPED, "leap_right", "allegro_left"]
        for _ in range(5):  # none is built again, and the unknown hand never
            time.sleep(0.1)
            assert len(jobs()) == 3
        engine.dispose()
