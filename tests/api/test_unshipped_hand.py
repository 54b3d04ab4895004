"""A hand the service does not ship, made for this test (the LEAP Hand scaled by 1.2, every
joint and link renamed) and written up only as its URDF and a mapping file, imports through
the CLI, builds, and serves answers whose joint angles put the fingertips on the object's faces
through its own URDF, by an independent forward kinematics (yourdfpy). Its mapping declares
its grasp types: the planar grasp and a pinch by the middle finger, no tripod."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yourdfpy

from offline.build import BuildParams, run_build
from offline.cli import main
from offline.grid import GridSpec
from service.store.hands import shipped_hand_files
from tests.api.conftest import make_settings, serve, sqlite_url

BASE = "leap_right"
NAME = "big_leap"
SCALE = 1.2
PREFIX = "big_"
GRID = GridSpec(0.01, 0.05, 0.01, 0.03, 0.09, 0.01)
PINCH_GRID = GridSpec(0.01, 0.03, 0.01, 0.02, 0.06, 0.01)
GRASP_TYPES = {"planar": {}, "pinch": {"opposed": "middle"}}


def _scaled(match: re.Match[str]) -> str:
    values = " ".join(repr(float(v) * SCALE) for v in match.group(2).split())
    return f'{match.group(1)}="{values}"'


def big_urdf(text: str) -> str:
    """Every length times SCALE, every joint and link name prefixed; no mesh is read."""
    text = re.sub(r'\b(xyz|size|radius)="([^"]*)"', _scaled, text)
    text = re.sub(r'<(link|joint) name="([^"]+)"', rf'<\1 name="{PREFIX}\2"', text)
    return re.sub(r'<(parent|child) link="([^"]+)"', rf'<\1 link="{PREFIX}\2"', text)


def big_mapping(text: str, urdf_file: str) -> str:
    data: dict[str, Any] = json.loads(text)
    data.update(name=NAME, urdf=urdf_file, grasp_types=GRASP_TYPES)
    data["root_link"] = PREFIX + data["root_link"]
    data["reference_joint"] = PREFIX + data["reference_joint"]
    data["palm"]["link"] = PREFIX + data["palm"]["link"]
    for finger in data["fingers"]:
        for joint in finger["joints"]:
            joint["name"] = PREFIX + joint["name"]
        tip = finger["fingertip"]
        tip["link"] = PREFIX + tip["link"]
        tip["centre"] = [SCALE * v for v in tip["centre"]]
        tip["radius"] = SCALE * tip["radius"]
    for box in data.get("collision_boxes", []):
        box.update(link=PREFIX + box["link"], size=[SCALE * v for v in box["size"]])
        box["xyz"] = [SCALE * v for v in box.get("xyz", [0, 0, 0])]
    return json.dumps(data, indent=2) + "\n"


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> tuple[str, Path, dict[str, Any]]:
    """The store with the test hand imported by the CLI and its table set built; the hand's
    URDF file and mapping."""
    folder = tmp_path_factory.mktemp("big_hand")
    files = shipped_hand_files(BASE)
    urdf = folder / "big_leap.urdf"
    urdf.write_text(big_urdf(files.urdf))
    mapping = folder / "big_leap.mapping.json"
    mapping.write_text(big_mapping(files.mapping, urdf.name))
    url = sqlite_url(folder / "grasp.db")
    assert (
        main(["hand", "import", str(urdf), "--mapping", str(mapping), "--database-url", url]) == 0
    )
    run_build(
        BuildParams(hand=NAME, grid=GRID, workers=1, off_grid_samples=10, physics_samples=0), url
    )
    run_build(
        BuildParams(hand=NAME, grasp_type="pinch", grid=PINCH_GRID, workers=1,
                    off_grid_samples=10, physics_samples=0), url,
    )  # fmt: skip
    return url, urdf, json.loads(mapping.read_text())


def tip_centres(urdf: Path, mapping: dict[str, Any], answer: dict[str, Any]) -> dict[str, Any]:
    """Fingertip sphere centres in the object frame through yourdfpy, by role."""
    robot = yourdfpy.URDF.load(
        str(urdf), load_meshes=False, build_scene_graph=True, load_collision_meshes=False
    )
    joints = answer["joints"]
    robot.update_cfg(dict(zip(joints["name"], joints["position"], strict=True)))
    x, y, z, w = answer["wrist"]["orientation"]
    wrist = np.eye(4)
    wrist[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    wrist[:3, 3] = answer["wrist"]["position"]
    out = {}
    for finger in mapping["fingers"]:
        tip = finger["fingertip"]
        pose = wrist @ robot.get_transform(frame_to=tip["link"], frame_from=mapping["root_link"])
        out[finger["role"]] = (pose[:3, :3] @ tip["centre"] + pose[:3, 3], tip["radius"])
    return out


def test_an_unshipped_hand_imports_builds_and_serves_grasps_on_the_faces(
    built: tuple[str, Path, dict[str, Any]],
) -> None:
    url, urdf, mapping = built
    with serve(make_settings(url)) as client:
        listed = {h["name"]: h for h in client.get("/hands").json()}
        assert listed[NAME]["active_table_version"] is not None
        assert listed[NAME]["shipped"] is False
        answered = 0
        for h in GRID.heights[:-1] + 0.004:  # off the grid
            for w in GRID.widths[:-1] + 0.005:
                r = client.post("/grasp", json={"height": h, "width": w, "hand": NAME})
                if r.status_code == 422:
                    assert r.json()["error"] == "ungraspable"
                    continue
                assert r.status_code == 200, r.text
                answer = r.json()
                assert answer["valid"] and answer["hand"] == NAME
                assert answer["wrist"]["link"] == PREFIX + "base"
                centres = tip_centres(urdf, mapping, answer)
                for role in answer["roles"]:  # a size the planar set refuses: the pinch's
                    centre, radius = centres[role]
                    side = -1.0 if role == "thumb" else 1.0
                    assert centre[0] == pytest.approx(side * (w / 2 + radius), abs=1e-6), role
                    assert centre[2] == pytest.approx(0.0, abs=1e-6), role
                    contact = answer["contacts"][role]
                    np.testing.assert_allclose(contact["fingertip_centre"], centre, atol=1e-6)
                    assert contact["point"][0] == pytest.approx(side * w / 2, abs=1e-6)
                for role in ("thumb", "middle"):
                    assert centres[role][0][1] == pytest.approx(0.0, abs=1e-6)
                answered += 1
        assert answered >= 8, f"only {answered} sizes of the grid answered"


def test_its_declared_types_are_served_with_their_roles_and_no_other(
    built: tuple[str, Path, dict[str, Any]], admin: dict[str, str]
) -> None:
    url, urdf, mapping = built
    with serve(make_settings(url)) as client:
        listed = client.get(f"/hands/{NAME}").json()["grasp_types"]
        assert [(t["name"], t["roles"]) for t in listed] == [
            ("planar", ["thumb", "index", "middle", "ring"]), ("pinch", ["thumb", "middle"]),
        ]  # fmt: skip
        assert all(t["active_table_version"] is not None for t in listed)
        w = 0.035
        r = client.post("/grasp", json={"height": 0.015, "width": w, "hand": NAME,
                                        "grasp_type": "pinch"})  # fmt: skip
        assert r.status_code == 200, r.text
        answer = r.json()
        assert answer["roles"] == ["thumb", "middle"] and set(answer["contacts"]) == {
            "thumb", "middle"
        }  # fmt: skip
        centres = tip_centres(urdf, mapping, answer)
        for role in ("thumb", "middle"):
            centre, radius = centres[role]
            side = -1.0 if role == "thumb" else 1.0
            assert centre[0] == pytest.approx(side * (w / 2 + radius), abs=1e-6), role
            assert centre[1] == pytest.approx(0.0, abs=1e-6) and abs(centre[2]) < 1e-6
        tripod = client.post("/grasp", json={"height": 0.015, "width": w, "hand": NAME,
                                             "grasp_type": "tripod"})  # fmt: skip
        assert tripod.status_code == 422
        assert tripod.json()["error"] == "grasp_type_not_served"
        assert "does not do the tripod grasp" in tripod.json()["message"]
        rebuild = client.post("/admin/rebuild", headers=admin,
                              json={"hand": NAME, "grasp_type": "tripod"})  # fmt: skip
        assert rebuild.status_code == 422, rebuild.text
        assert rebuild.json()["field"] == "grasp_type"
        assert "its types are planar, pinch" in rebuild.json()["message"]
