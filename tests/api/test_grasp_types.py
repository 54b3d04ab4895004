"""Grasp types over HTTP: a pinch table set next to the paper's, answered by name, by the
default order, in a batch and for a box, checked through the hand's URDF (yourdfpy)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from offline.build import run_build
from offline.grid import GridSpec
from service.core.hand.model import load_hand
from tests.api.conftest import copy_store, make_settings, serve
from tests.api.minibuild import HAND, build_params
from tests.api.test_box import check_candidate
from tests.core import reference
from tests.core.urdf_fk import shipped_kinematics

MODEL = load_hand(HAND)
URDF_FK = shipped_kinematics(HAND)
TOL = 1e-6  # m
# A pinch set on small sizes (15 mm is below the planar mini set's widths).
PINCH_GRID = GridSpec(0.005, 0.035, 0.005, 0.01, 0.06, 0.005)
ON_TABLE = {"normal": [0, 0, 1], "offset": 0.0}


def _box(size: list[float]) -> dict[str, Any]:
    return {
        "size": size,
        "pose": {"position": [0.4, 0.0, size[2] / 2], "orientation": [0, 0, 0, 1]},
    }


@pytest.fixture(scope="module")
def client(seeded_template: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    """The mini planar set (version 1) and a pinch set (version 2), both active."""
    url = copy_store(seeded_template, tmp_path_factory.mktemp("types") / "grasp.db")
    pinch = replace(build_params(), grasp_type="pinch", grid=PINCH_GRID)
    version, _ = run_build(pinch, url)
    assert version == 2
    with serve(make_settings(url)) as c:
        yield c


def _tips_in_world(answer: dict[str, Any]) -> dict[str, np.ndarray]:
    wrist = np.eye(4)
    wrist[:3, :3] = Rotation.from_quat(answer["wrist"]["orientation"]).as_matrix()
    wrist[:3, 3] = answer["wrist"]["position"]
    poses = URDF_FK.poses(
        reference.joint_cfg(answer["joints"]["name"], answer["joints"]["position"])
    )
    out = {}
    for role in answer["roles"]:
        tip = MODEL.tip(role)
        out[role] = (wrist @ poses[tip.link] @ np.array([*tip.centre, 1.0]))[:3]
    return out


def test_the_hand_lists_its_types_and_their_active_sets(client: TestClient) -> None:
    hand = client.get(f"/hands/{HAND}").json()
    types = {t["name"]: t for t in hand["grasp_types"]}
    assert set(types) == {"pinch", "tripod", "planar"}
    assert types["planar"]["active_table_version"] == 1 == hand["active_table_version"]
    assert types["pinch"]["active_table_version"] == 2
    assert types["tripod"]["active_table_version"] is None
    assert types["pinch"]["roles"] == ["thumb", "index"]
    listed = {t["version"]: t for t in client.get("/tables").json()}
    assert listed[2]["grasp_type"] == "pinch" and listed[2]["active"] and listed[1]["active"]


def test_a_pinch_by_name_puts_two_fingertips_on_the_faces(client: TestClient) -> None:
    r = client.post("/grasp", json={"height": 0.01, "width": 0.02, "grasp_type": "pinch"})
    assert r.status_code == 200, r.text
    answer = r.json()
    assert answer["grasp_type"] == "pinch" and answer["table_version"] == 2
    assert answer["roles"] == ["thumb", "index"] and set(answer["contacts"]) == {"thumb", "index"}
    tips = _tips_in_world(answer)  # object frame: the answer has no object pose
    r_t, r_i = MODEL.tip("thumb").radius, MODEL.tip("index").radius
    assert tips["thumb"][0] == pytest.approx(-0.01 - r_t, abs=TOL)
    assert tips["index"][0] == pytest.approx(0.01 + r_i, abs=TOL)
    for role in ("thumb", "index"):
        np.testing.assert_allclose(
            answer["contacts"][role]["fingertip_centre"], tips[role], atol=TOL
        )


def test_a_type_without_an_active_set_is_422_naming_it(client: TestClient) -> None:
    r = client.post("/grasp", json={"height": 0.01, "width": 0.03, "grasp_type": "tripod"})
    assert r.status_code == 422
    error = r.json()["error"]
    assert error == "grasp_type_not_served" and r.json()["field"] == "grasp_type"
    assert "tripod" in r.json()["message"] and "/admin/rebuild" in r.json()["message"]
    r = client.post("/grasp", json={"height": 0.01, "width": 0.03, "grasp_type": "power"})
    assert r.status_code == 422 and r.json()["field"] == "grasp_type"


def test_without_a_type_the_first_type_of_the_default_order_that_takes_it_answers(
    client: TestClient,
) -> None:
    planar = client.post("/grasp", json={"height": 0.03, "width": 0.05}).json()
    assert planar["grasp_type"] == "planar"  # both take it: the paper's first
    # 15 mm is below the planar set's widths; the pinch set takes it
    assert (
        client.post(
            "/grasp", json={"height": 0.01, "width": 0.015, "grasp_type": "planar"}
        ).status_code
        == 422
    )
    small = client.post("/grasp", json={"height": 0.01, "width": 0.015})
    assert small.status_code == 200 and small.json()["grasp_type"] == "pinch"
    batch = client.post(
        "/grasp/batch",
        json={"items": [
            {"height": 0.03, "width": 0.05},
            {"height": 0.01, "width": 0.015},
            {"height": 0.01, "width": 0.02, "grasp_type": "pinch"},
            {"height": 0.01, "width": 0.02, "grasp_type": "tripod"},
        ]},
    ).json()["results"]  # fmt: skip
    assert [item["status"] for item in batch] == [200, 200, 200, 422]
    assert batch[3]["error"]["error"] == "grasp_type_not_served"
    assert [item["answer"]["grasp_type"] for item in batch[:3]] == ["planar", "pinch", "pinch"]


def test_a_box_searches_the_next_type_only_while_it_lacks_candidates(client: TestClient) -> None:
    body = {"box": _box([0.05, 0.1, 0.06]), "support": ON_TABLE, "symmetric": "all"}
    one = client.post("/grasp/box", json={**body, "max_candidates": 1})
    assert one.status_code == 200, one.text
    assert one.json()["considered"] == 24  # the planar set gave it: pinch was not searched
    assert [c["grasp_type"] for c in one.json()["candidates"]] == ["planar"]
    many = client.post("/grasp/box", json={**body, "max_candidates": 24}).json()
    kinds = [c["grasp_type"] for c in many["candidates"]]
    assert many["considered"] == 48 and kinds[0] == "planar" and "pinch" in kinds, kinds
    assert kinds == sorted(kinds, key=["planar", "pinch"].index)  # the types in order
    first = many["candidates"][0]
    assert {k: first[k] for k in ("box_axes", "depth", "slide")} == {
        k: one.json()["candidates"][0][k] for k in ("box_axes", "depth", "slide")
    }


def test_a_small_cube_on_a_table_is_taken_by_a_pinch_on_its_faces(client: TestClient) -> None:
    half = 0.0225
    cube = {"box": _box([2 * half] * 3), "support": ON_TABLE, "max_candidates": 3}
    planar = client.post("/grasp/box", json={**cube, "grasp_type": "planar"})
    assert planar.status_code == 422  # the paper's index and ring land beyond its edges
    r = client.post("/grasp/box", json=cube)
    assert r.status_code == 200, r.text
    found = r.json()
    assert found["count"] >= 1 and found["considered"] == 48  # 24 frames of both types
    for candidate in found["candidates"]:
        answer = candidate["answer"]
        assert candidate["grasp_type"] == answer["grasp_type"] == "pinch"
        tips = _tips_in_world(answer)
        for role in answer["roles"]:
            # on a face of the cube: the centre one radius outside it, within the face
            local = tips[role] - np.array([0.4, 0.0, half])
            assert np.abs(local).max() == pytest.approx(half + MODEL.tip(role).radius, abs=TOL)
            assert (np.sort(np.abs(local))[:2] <= half + TOL).all()
        assert candidate["support_clearance"] >= 0.0
        check_candidate(candidate, cube["box"], ON_TABLE)


def test_a_grasp_through_the_table_centred_is_slid_along_the_face_and_answered(
    client: TestClient,
) -> None:
    """A side pinch of a 45 mm cube on a table: centred on the face, the fingers beside the
    index go through the table; slid along the fingers' line they clear it."""
    cube = {"box": _box([0.045] * 3), "support": ON_TABLE, "grasp_type": "pinch",
            "max_candidates": 24, "symmetric": "all"}  # fmt: skip
    r = client.post("/grasp/box", json=cube)
    assert r.status_code == 200, r.text
    candidates = r.json()["candidates"]
    slid = [c for c in candidates if abs(c["slide"]) > 1e-6]
    assert slid and any(c["box_axes"]["approach_face"][1] != "z" for c in slid)  # side grasps
    for c in candidates:
        check_candidate(c, cube["box"], ON_TABLE)  # on the faces, above the table
