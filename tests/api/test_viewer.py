"""What the viewer draws from, over HTTP: ``POST /hands/{name}/forward_kinematics`` checked
through the hand's URDF (yourdfpy), ``GET /tables/{version}/map`` against the samples, and
``GET /viewer`` with its vendored assets (the page in a browser: test_viewer_browser.py)."""

from __future__ import annotations

import base64
import hashlib
import json
import re
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from service.api.viewer import VIEWER_DIR
from service.core.hand.model import load_hand
from service.core.hand.roles import FINGER_ROLES
from tests.api.conftest import make_settings, sqlite_url
from tests.core import reference
from tests.core.urdf_fk import shipped_kinematics

HAND = "allegro_right"
MODEL = load_hand(HAND)
URDF_FK = shipped_kinematics(HAND)
BOXES = reference.obstacle_boxes(MODEL, URDF_FK)
TOL = 1e-9  # m, and on rotation entries
POSTURE_WRIST = {"pregrasp": ("approach", "pregrasp_wrist"), "grasp": ("wrist",)}


def _matrix(position: Any, orientation: Any) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(orientation).as_matrix()
    m[:3, 3] = position
    return m


def _answer(client: TestClient, seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    pose = {
        "position": rng.normal(0, 0.2, 3).tolist(),
        "orientation": Rotation.random(random_state=seed).as_quat().tolist(),
    }
    body = {"height": 0.03, "width": 0.05, "hand": HAND, "object_pose": pose}
    response = client.post("/grasp", json=body)
    assert response.status_code == 200, response.text
    return response.json()


def _wrist_of(answer: dict[str, Any], posture: str) -> dict[str, Any]:
    wrist = answer
    for key in POSTURE_WRIST.get(posture, ("wrist",)):
        wrist = wrist[key]
    return wrist


def _placed(client: TestClient, joints: dict[str, Any], wrist: Any) -> dict[str, Any]:
    body: dict[str, Any] = {"joints": joints}
    if wrist is not None:
        body["wrist"] = wrist
    response = client.post(f"/hands/{HAND}/forward_kinematics", json=body)
    assert response.status_code == 200, response.text
    return response.json()


@pytest.mark.parametrize("posture", ["pregrasp", "grasp", "squeeze"])
def test_every_link_box_and_sphere_is_where_the_urdf_puts_it(
    shared_client: TestClient, posture: str
) -> None:
    for seed in range(3):
        answer = _answer(shared_client, seed)
        joints, wrist = answer["postures"][posture], _wrist_of(answer, posture)
        placed = _placed(shared_client, joints, wrist)
        assert placed["frame"] == "world" and placed["root_link"] == MODEL.root_link
        world = _matrix(wrist["position"], wrist["orientation"])
        urdf = {
            link: world @ pose
            for link, pose in URDF_FK.poses(
                reference.joint_cfg(joints["name"], joints["position"])
            ).items()
        }
        links = {link["name"]: link for link in placed["links"]}
        assert set(links) <= set(urdf) and MODEL.root_link in links
        assert {j.child for j in MODEL.joints} <= set(links)
        for name, link in links.items():
            np.testing.assert_allclose(
                _matrix(link["position"], link["orientation"]), urdf[name], atol=TOL, err_msg=name
            )
        expected_boxes = sorted(
            (b.link, *np.round((urdf[b.link] @ b.origin)[:3, 3], 9), *np.round(b.size, 9))
            for b in BOXES
        )
        got_boxes = sorted(
            (b["link"], *np.round(b["position"], 9), *np.round(b["size"], 9))
            for b in placed["boxes"]
        )
        assert got_boxes == expected_boxes
        for b in placed["boxes"]:  # the box's axes too: the URDF origin of the matching one
            match = next(
                u
                for u in BOXES
                if u.link == b["link"]
                and np.allclose((urdf[u.link] @ u.origin)[:3, 3], b["position"], atol=TOL)
            )
            np.testing.assert_allclose(
                Rotation.from_quat(b["orientation"]).as_matrix(),
                (urdf[match.link] @ match.origin)[:3, :3],
                atol=TOL,
            )
        roles = {f.name: f.role for f in MODEL.fingers}
        spheres = {roles[s["finger"]]: s for s in placed["spheres"]}
        centres = reference.tip_centres(MODEL, urdf)  # thumb, index, middle, ring
        for k, role in enumerate(FINGER_ROLES):
            np.testing.assert_allclose(spheres[role]["position"], centres[k], atol=TOL)
            assert spheres[role]["radius"] == pytest.approx(MODEL.tip(role).radius)
            if posture == "grasp":  # the answer's own fingertip centres, placed independently
                np.testing.assert_allclose(
                    spheres[role]["position"],
                    answer["contacts"][role]["fingertip_centre"],
                    atol=TOL,
                )


def test_without_a_wrist_poses_are_in_the_root_frame_and_order_is_free(
    shared_client: TestClient,
) -> None:
    joints = _answer(shared_client, 7)["joints"]
    placed = _placed(shared_client, joints, None)
    assert placed["frame"] == "root"
    root = next(link for link in placed["links"] if link["name"] == MODEL.root_link)
    np.testing.assert_allclose(root["position"], [0, 0, 0], atol=TOL)
    np.testing.assert_allclose(np.abs(root["orientation"]), [0, 0, 0, 1], atol=TOL)
    shuffled = {"name": joints["name"][::-1], "position": joints["position"][::-1]}
    assert _placed(shared_client, shuffled, None) == placed
    bare = {"position": [0.1, 0.2, 0.3], "orientation": [0, 0, 0, 1]}
    assert _placed(shared_client, joints, bare)["frame"] == "given"


def _fk_body(**changes: Any) -> dict[str, Any]:
    names = MODEL.actuated_joint_names
    body: dict[str, Any] = {
        "joints": {"name": list(names), "position": [0.0] * len(names)},
        "wrist": {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]},
    }
    for key, value in changes.items():
        part, _, field = key.partition("__")
        body[part][field] = value
    return body


NAMES = MODEL.actuated_joint_names


@pytest.mark.parametrize(
    ("body", "field", "words"),
    [
        (_fk_body(joints__name=NAMES[:-1], joints__position=[0.0] * 15), "joints.name", "lacks"),
        (_fk_body(joints__name=[*NAMES[:-1], "elbow"]), "joints.name", "unknown"),
        (_fk_body(joints__name=[*NAMES[:-1], NAMES[0]]), "joints.name", "repeats"),
        (_fk_body(joints__position=[0.0] * 3), "joints", "one angle per name"),
        (_fk_body(joints__position=["0"] * 16), "joints.position", ""),
        (_fk_body(wrist__orientation=[0, 0, 0, 2]), "wrist.orientation", "unit quaternion"),
        (_fk_body(wrist__link="link_3.0"), "wrist.link", "root link"),
        (_fk_body(wrist__frame="camera"), "wrist.frame", ""),
    ],
)
def test_bad_forward_kinematics_requests_name_the_field(
    shared_client: TestClient, body: dict[str, Any], field: str, words: str
) -> None:
    response = shared_client.post(f"/hands/{HAND}/forward_kinematics", json=body)
    assert response.status_code == 422, response.text
    error = response.json()
    assert error["field"] == field, error
    assert words in error["message"], error


def test_forward_kinematics_of_an_unknown_hand_is_404(shared_client: TestClient) -> None:
    response = shared_client.post("/hands/nope/forward_kinematics", json=_fk_body())
    assert response.status_code == 404
    assert response.json()["error"] == "unknown_hand"


def test_the_map_is_the_samples_on_their_grid(shared_client: TestClient) -> None:
    table = shared_client.get("/tables/1").json()
    page = shared_client.get("/tables/1/samples", params={"limit": 1000}).json()
    assert page["total"] == len(page["items"]) > 0
    response = shared_client.get("/tables/1/map")
    assert response.status_code == 200
    grid = response.json()
    assert grid["version"] == 1 and grid["hand"] == HAND
    assert len(grid["heights"]) * len(grid["widths"]) == page["total"]
    for s in page["items"]:
        i, j = s["i"], s["j"]
        assert grid["heights"][i] == s["height"] and grid["widths"][j] == s["width"]
        assert grid["region"][i][j] == s["region"]
        assert grid["q"][i][j] == s["q"]
        assert grid["q_table"][i][j] == s["q_table"]
        assert grid["feasible"][i][j] is s["feasible"]
        assert grid["table_valid"][i][j] is bool(s["table_valid"])
    assert np.all(np.diff(grid["heights"]) > 0) and np.all(np.diff(grid["widths"]) > 0)
    checks = grid["physics"]
    assert len(checks) == table["physics"]["n"] > 0
    assert sum(c["held"] for c in checks) == table["physics"]["ok"]
    for c in checks:
        assert grid["heights"][c["i"]] == c["height"] and grid["widths"][c["j"]] == c["width"]


def test_the_map_of_an_unknown_version_is_404(shared_client: TestClient) -> None:
    response = shared_client.get("/tables/999/map")
    assert response.status_code == 404


def test_the_hands_name_the_default_one_the_viewer_opens_on(shared_client: TestClient) -> None:
    """GET /hands marks the server's default hand (GRASP_DEFAULT_HAND), the one the viewer
    opens on without ``?hand=`` (in a browser, with another default: test_viewer_browser.py)."""
    default = shared_client.app.state.grasp.settings.default_hand
    hands = shared_client.get("/hands").json()
    assert [h["name"] for h in hands if h["default"]] == [default]
    for h in hands:
        assert shared_client.get(f"/hands/{h['name']}").json()["default"] is h["default"]


# --- the page and its assets ------------------------------------------------------------------


@pytest.fixture(scope="module")
def http(tmp_path_factory: pytest.TempPathFactory) -> TestClient:
    from service.api.app import create_app

    # no lifespan: the page and its assets need no store
    return TestClient(create_app(make_settings(sqlite_url(tmp_path_factory.mktemp("v") / "g.db"))))


def _import_map(html: str) -> tuple[str, dict[str, str]]:
    found = re.search(r'<script type="importmap">(.*?)</script>', html, re.DOTALL)
    assert found, "no import map"
    return found.group(1), json.loads(found.group(1))["imports"]


def test_the_page_loads_only_its_own_vendored_assets(http: TestClient) -> None:
    response = http.get("/viewer")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/html")
    html = response.text
    text, imports = _import_map(html)
    digest = base64.b64encode(hashlib.sha256(text.encode()).digest()).decode()
    policy = response.headers["content-security-policy"]
    assert "default-src 'self'" in policy
    assert f"script-src 'self' 'sha256-{digest}'" in policy  # the import map, and nothing else
    urls = re.findall(r'<(?:script|link)\b[^>]*?\b(?:src|href)="([^"]*)"', html)
    urls = [u for u in urls if not u.startswith("data:")] + list(imports.values())
    assert {u.rsplit("/", 1)[-1] for u in urls} == {
        "viewer.css",
        "viewer.js",
        "three.module.js",
        "OrbitControls.js",
    }
    for url in [*urls, "static/viewer/three/three.core.js"]:  # three.module.js imports it
        path = "/" + url.removeprefix("./")
        assert path.startswith("/static/viewer/"), url  # relative: a proxy prefix works
        served = http.get(path)
        assert served.status_code == 200, url
        assert served.content == (VIEWER_DIR / path.removeprefix("/static/viewer/")).read_bytes()
    for name in ("index.html", "viewer.js", "viewer.css"):
        source = (VIEWER_DIR / name).read_text()
        assert "http://" not in source and "https://" not in source, name


def test_three_js_is_vendored_with_its_licence_and_pinned_version() -> None:
    readme = (VIEWER_DIR / "README.md").read_text()
    version = re.search(r"`three@0\.(\d+)\.\d+`", readme)
    assert version, "the README names the pinned three.js version"
    core = (VIEWER_DIR / "three" / "three.core.js").read_text()
    assert f"const REVISION = '{version.group(1)}';" in core
    assert "MIT License" in (VIEWER_DIR / "three" / "LICENSE").read_text()
    listed = set(re.findall(r"`(three/[\w.]+)`", readme))
    assert listed == {f"three/{p.name}" for p in (VIEWER_DIR / "three").iterdir()}


def test_the_map_is_gzipped_on_request_and_the_same_either_way(shared_client: TestClient) -> None:
    plain = shared_client.get("/tables/1/map", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers
    zipped = shared_client.get("/tables/1/map", headers={"Accept-Encoding": "gzip"})
    assert zipped.headers["content-encoding"] == "gzip"
    assert zipped.json() == plain.json()  # httpx decodes it
    assert int(zipped.headers["content-length"]) < len(plain.content)
