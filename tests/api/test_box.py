"""``POST /grasp/box``: a box and its pose in, ranked world-frame grasps out, checked through
the hand's URDF (yourdfpy), not the service's kinematics: the fingertips on the chosen faces,
no collision box or fingertip sphere through the support plane, in the grasp posture and in
the pre-grasp posture at both ends of the approach."""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from service.core.hand.model import HandModel, load_hand
from service.core.hand.roles import FINGER_ROLES
from tests.core import reference
from tests.core.urdf_fk import UrdfKinematics, shipped_kinematics

HAND = "allegro_right"
TOL = 1e-6  # m
AXIS = {"x": 0, "y": 1, "z": 2}


@dataclass(frozen=True)
class HandRef:
    """What the URDF says of a hand (yourdfpy), plus the model's fingertip spheres."""

    model: HandModel
    urdf_fk: UrdfKinematics
    boxes: list[Any]
    radii: np.ndarray


def hand_ref(hand: str = HAND) -> HandRef:
    return _hand_ref(hand)  # one cache key per hand, however it is called


@cache
def _hand_ref(hand: str) -> HandRef:
    model, urdf_fk = load_hand(hand), shipped_kinematics(hand)
    return HandRef(model, urdf_fk, reference.obstacle_boxes(model, urdf_fk),
                   reference.radii(model))  # fmt: skip


def _pose(position: Any, orientation: Any) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = Rotation.from_quat(orientation).as_matrix()
    m[:3, 3] = position
    return m


def _hand_in_world(
    wrist: dict[str, Any], names: list[str], q: list[float], ref: HandRef | None = None
) -> dict[str, Any]:
    """The URDF's link poses in the world for a wrist pose and joint vector."""
    world = _pose(wrist["position"], wrist["orientation"])
    poses = (ref or hand_ref()).urdf_fk.poses(reference.joint_cfg(names, q))
    return {link: world @ pose for link, pose in poses.items()}


def _lowest(poses: dict[str, Any], normal: np.ndarray, ref: HandRef) -> float:
    """Least n · p over every collision box corner and fingertip sphere."""
    low = np.inf
    for b in ref.boxes:
        pose = poses[b.link] @ b.origin
        reach = np.abs(normal @ pose[:3, :3]) @ (b.size / 2)
        low = min(low, float(normal @ pose[:3, 3] - reach))
    centres = reference.tip_centres(ref.model, poses)
    return min(low, float((centres @ normal - ref.radii).min()))


def _check_idle_fingers_clear(
    ref: HandRef,
    answer: dict[str, Any],
    poses: dict[str, Any],
    size: np.ndarray,
    box_pose: np.ndarray,
) -> None:
    """The fingers that the grasp type does not use: no point of a lattice over their collision
    boxes (reference.box_lattice) and no fingertip sphere inside the box."""
    idle = [role for role in FINGER_ROLES if role not in answer["roles"]]
    links = {ref.urdf_fk.child(j) for role in idle for j in ref.model.finger(role).joints}
    boxes = [b for b in ref.boxes if b.link in links]
    points = reference.box_lattice(boxes, poses, np.eye(3), np.zeros(3))
    in_box = np.abs((points - box_pose[:3, 3]) @ box_pose[:3, :3])
    assert not (in_box < size / 2 - TOL).all(axis=1).any(), idle
    for role in idle:
        tip = ref.model.tip(role)
        centre = (poses[tip.link] @ np.array([*tip.centre, 1.0]))[:3]
        local = (centre - box_pose[:3, 3]) @ box_pose[:3, :3]
        gap = np.linalg.norm(np.maximum(np.abs(local) - size / 2, 0.0))
        assert gap >= tip.radius - TOL, (role, gap)


def check_candidate(
    c: dict[str, Any], box: dict[str, Any], support: dict[str, Any] | None, hand: str = HAND
) -> None:
    """Through the URDF: the grasp type's fingertips on the candidate's faces, the grasp
    plane at its depth, and no hand part through the support in the grasp and pre-grasp
    postures at both ends of the approach."""
    ref = hand_ref(hand)
    radii = ref.radii
    answer = c["answer"]
    names = answer["joints"]["name"]
    size = np.array(box["size"])
    box_pose = _pose(box["pose"]["position"], box["pose"]["orientation"])
    poses = _hand_in_world(answer["wrist"], names, answer["postures"]["grasp"]["position"], ref)
    used = [f for f, role in enumerate(FINGER_ROLES) if role in answer["roles"]]
    centres = reference.tip_centres(ref.model, poses)[used]  # world, the grasp type's fingers
    in_box = (centres - box_pose[:3, 3]) @ box_pose[:3, :3]
    i = AXIS[c["box_axes"]["width"]]
    thumb_sign = 1.0 if c["box_axes"]["thumb_face"][0] == "+" else -1.0
    assert c["box_axes"]["thumb_face"][1] == c["box_axes"]["width"]
    sides = np.array([thumb_sign if FINGER_ROLES[f] == "thumb" else -thumb_sign for f in used])
    # each sphere touches its face from outside: the centre a radius beyond it
    np.testing.assert_allclose(in_box[:, i], sides * (size[i] / 2 + radii[used]), atol=TOL)
    contacts = in_box.copy()
    contacts[:, i] = sides * size[i] / 2
    for other in {0, 1, 2} - {i}:  # the contact point inside the face's rectangle
        assert (np.abs(contacts[:, other]) <= size[other] / 2 + TOL).all(), (other, contacts)
    j = AXIS[c["box_axes"]["approach_face"][1]]
    sign = 1.0 if c["box_axes"]["approach_face"][0] == "+" else -1.0
    # the fingertip centres on the grasp plane, the depth inwards from the approached face
    np.testing.assert_allclose(sign * (sign * size[j] / 2 - in_box[:, j]), c["depth"], atol=TOL)
    assert c["depth"] < size[j]  # the box goes on below the grasp plane
    assert c["width"] == pytest.approx(size[i])
    _check_idle_fingers_clear(ref, answer, poses, size, box_pose)
    if support is not None:
        n = np.array(support["normal"]) / np.linalg.norm(support["normal"])
        offset = support.get("offset", 0.0)
        pre = answer["approach"]["pregrasp_wrist"]
        pre_q = answer["postures"]["pregrasp"]["position"]
        lows = [_lowest(poses, n, ref)] + [
            _lowest(_hand_in_world(wrist, names, pre_q, ref), n, ref)
            for wrist in (answer["wrist"], pre)
        ]
        assert min(lows) >= offset - TOL
        assert min(lows) - offset == pytest.approx(c["support_clearance"], abs=TOL)


def _keeps_edge_margin(c: dict[str, Any], box: dict[str, Any]) -> bool:
    """The ranking's first key, from the URDF: every contact of the candidate, centred on
    its face (its slide along the fingers' line undone), a fingertip radius inside the
    face's edges."""
    answer = c["answer"]
    size = np.array(box["size"])
    box_pose = _pose(box["pose"]["position"], box["pose"]["orientation"])
    poses = _hand_in_world(answer["wrist"], answer["joints"]["name"],
                           answer["postures"]["grasp"]["position"])  # fmt: skip
    ref = hand_ref()
    centres = reference.tip_centres(ref.model, poses)
    radii = ref.radii
    in_box = (centres - box_pose[:3, 3]) @ box_pose[:3, :3]
    i, j = AXIS[c["box_axes"]["width"]], AXIS[c["box_axes"]["approach_face"][1]]
    k = 3 - i - j
    thumb_sign = 1.0 if c["box_axes"]["thumb_face"][0] == "+" else -1.0
    approach_sign = 1.0 if c["box_axes"]["approach_face"][0] == "+" else -1.0
    o_y = np.cross(approach_sign * np.eye(3)[j], -thumb_sign * np.eye(3)[i])  # O's y, box frame
    for f, role in enumerate(FINGER_ROLES):
        if role in answer["roles"]:
            along = in_box[f, k] - c["slide"] * o_y[k]
            margin = min(size[j] / 2 - abs(in_box[f, j]), size[k] / 2 - abs(along))
            if margin < radii[f] - TOL:
                return False
    return True


def _random_box(rng: np.random.Generator) -> dict[str, Any]:
    return {
        "size": rng.uniform(0.02, 0.16, 3).tolist(),
        "pose": {
            "position": rng.uniform(-0.5, 0.5, 3).tolist(),
            "orientation": Rotation.random(random_state=rng).as_quat().tolist(),
        },
    }


def _resting_support(box: dict[str, Any]) -> dict[str, Any]:
    """A table under the box: world z up through the box's lowest corner."""
    pose = _pose(box["pose"]["position"], box["pose"]["orientation"])
    half = np.abs(pose[:3, :3]) @ (np.array(box["size"]) / 2)
    return {"normal": [0.0, 0.0, 1.0], "offset": float(pose[2, 3] - half[2])}


def _random_body(rng: np.random.Generator, on_a_table: bool) -> dict[str, Any]:
    """A random box, resting on a support plane or in free space."""
    box = _random_box(rng)
    return {"box": box, "support": _resting_support(box)} if on_a_table else {"box": box}


def _every_variant(
    client: TestClient, seed: int, count: int
) -> Iterator[tuple[dict[str, Any], list[dict[str, Any]]]]:
    """(body, all 24 variants' candidates) of the graspable ones among ``count`` random boxes,
    every other one on a table."""
    rng = np.random.default_rng(seed)
    for n in range(count):
        body = _random_body(rng, on_a_table=n % 2 == 1)
        r = client.post("/grasp/box", json={**body, "max_candidates": 24, "symmetric": "all"})
        if r.status_code != 422:
            assert r.status_code == 200, r.json()
            yield body, r.json()["candidates"]


def test_random_boxes_give_grasps_on_their_faces_above_the_support(
    shared_client: TestClient,
) -> None:
    rng = np.random.default_rng(12)
    answered = 0
    for n in range(40):
        body = _random_body(rng, on_a_table=n % 2 == 1)
        box, support = body["box"], body.get("support")
        r = shared_client.post("/grasp/box", json={**body, "max_candidates": 6})
        if r.status_code == 422:
            assert r.json()["error"] == "ungraspable" and "cannot be grasped" in r.json()["message"]
            continue
        assert r.status_code == 200, r.json()
        result = r.json()
        assert result["count"] == len(result["candidates"]) >= 1
        ranks = [(_keeps_edge_margin(c, box), c["q"]) for c in result["candidates"]]
        # ranked by the contacts' edge margin, then Q
        assert all(a[0] > b[0] or (a[0] == b[0] and a[1] >= b[1] - 1e-3)
                   for a, b in itertools.pairwise(ranks))  # fmt: skip
        ways = [(c["box_axes"]["width"], c["box_axes"]["approach_face"][1])
                for c in result["candidates"]]  # fmt: skip
        assert len(set(ways)) == len(ways)  # deduplicated: one per way of taking the box
        for c in result["candidates"]:
            assert c["answer"]["wrist"]["frame"] == "world" and c["answer"]["valid"]
            check_candidate(c, box, support)
        answered += 1
    assert answered >= 8


def test_candidates_are_ranked_and_are_the_tables_own_answers(shared_client: TestClient) -> None:
    """Every candidate is the table's answer for its (depth, width), as ``POST /grasp`` gives
    it, and the candidates come by the contacts' edge margin, then Q (to 1e-3), then depth,
    then support clearance."""
    seen = 0
    for body, candidates in _every_variant(shared_client, seed=3, count=24):
        for a, b in itertools.pairwise(candidates):
            qa = (_keeps_edge_margin(a, body["box"]), round(a["q"] / 1e-3))
            qb = (_keeps_edge_margin(b, body["box"]), round(b["q"] / 1e-3))
            assert qa >= qb
            if qa == qb:
                assert a["depth"] >= b["depth"]
                if a["depth"] == b["depth"] and "support" in body:
                    assert a["support_clearance"] >= b["support_clearance"] - 1e-9
        frames = [tuple(c["box_axes"].values()) for c in candidates]
        assert len(set(frames)) == len(frames)  # one depth per frame
        for c in candidates:
            one = shared_client.post("/grasp", json={"height": c["depth"], "width": c["width"]})
            assert one.status_code == 200, one.json()
            table = one.json()
            assert c["answer"]["quality"] == table["quality"]
            assert c["answer"]["joints"] == table["joints"]
            assert c["answer"]["postures"] == table["postures"]
            seen += 1
    assert seen >= 20


def test_a_box_too_thin_for_any_grasp_plane_is_refused(shared_client: TestClient) -> None:
    box = {"size": [0.005, 0.006, 0.007], "pose": {"position": [0, 0, 0],
                                                  "orientation": [0, 0, 0, 1]}}  # fmt: skip
    r = shared_client.post("/grasp/box", json={"box": box})
    assert r.status_code == 422 and r.json()["error"] == "ungraspable"
    assert "5 × 6 × 7 mm is too thin" in r.json()["message"], r.json()


def test_fewer_candidates_are_the_first_ones_and_dedupe_keeps_each_ways_best(
    shared_client: TestClient,
) -> None:
    checked = 0
    for body, every in _every_variant(shared_client, seed=8, count=16):
        few = shared_client.post("/grasp/box", json={**body, "max_candidates": 2,
                                                     "symmetric": "all"})  # fmt: skip
        assert few.json()["candidates"] == every[:2]
        best_of_way: dict[tuple[str, str], dict[str, Any]] = {}
        for c in every:
            best_of_way.setdefault((c["box_axes"]["width"], c["box_axes"]["approach_face"][1]), c)
        dedupe = shared_client.post("/grasp/box", json={**body, "max_candidates": 24})
        assert [{**c, "rank": 0} for c in dedupe.json()["candidates"]] == [
            {**c, "rank": 0} for c in best_of_way.values()
        ]
        checked += 1
    assert checked >= 5


def test_refusals_name_why_no_candidate_holds(shared_client: TestClient) -> None:
    at_origin = {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]}
    above = {"normal": [0, 0, 1], "offset": 0.5}  # every hand is below this "table"
    r = shared_client.post(
        "/grasp/box", json={"box": {"size": [0.05, 0.1, 0.06], "pose": at_origin}, "support": above}
    )
    assert r.status_code == 422 and r.json()["error"] == "ungraspable"
    message = r.json()["message"]
    assert "takes the hand through the support plane" in message, message
    best = float(message.split("the best clearance is ")[1].split(" m")[0])
    assert -0.5 - 0.3 < best < 0.0  # the hand's highest placement, still below the plane
    plate = {"size": [0.05, 0.012, 0.05], "pose": at_origin}  # too short for the fingers' spread
    r = shared_client.post("/grasp/box", json={"box": plate})
    assert r.status_code == 422, r.json()
    assert "puts a fingertip beyond the box's edge" in r.json()["message"], r.json()


def test_a_box_on_a_table_is_never_taken_through_the_table(shared_client: TestClient) -> None:
    box = {"size": [0.05, 0.1, 0.06], "pose": {"position": [0.3, 0.0, 0.03],
                                               "orientation": [0, 0, 0, 1]}}  # fmt: skip
    free = shared_client.post("/grasp/box", json={"box": box, "max_candidates": 24,
                                                  "symmetric": "all"}).json()  # fmt: skip
    support = {"normal": [0, 0, 2.0], "offset": 0.0}  # any length: normalised
    body = {"box": box, "support": support, "max_candidates": 24, "symmetric": "all"}
    held = shared_client.post("/grasp/box", json=body)
    assert held.status_code == 200, held.json()
    faces = {c["box_axes"]["approach_face"] for c in held.json()["candidates"]}
    assert "-z" not in faces  # from below means through the table
    assert "-z" in {c["box_axes"]["approach_face"] for c in free["candidates"]}
    for c in held.json()["candidates"]:
        check_candidate(c, box, {"normal": [0, 0, 1.0], "offset": 0.0})
    dedupe = shared_client.post("/grasp/box", json={"box": box, "support": support,
                                                    "max_candidates": 24}).json()  # fmt: skip
    assert 1 <= dedupe["count"] <= held.json()["count"]


def test_an_ungraspable_box_names_the_best_candidates_shortfall(shared_client: TestClient) -> None:
    r = shared_client.post(
        "/grasp/box",
        json={"box": {"size": [0.3, 0.3, 0.3], "pose": {"position": [0, 0, 0],
                                                        "orientation": [0, 0, 0, 1]}}},
    )  # fmt: skip
    assert r.status_code == 422 and r.json()["error"] == "ungraspable"
    assert "best candidate" in r.json()["message"] and "300 × 300 × 300 mm" in r.json()["message"]


GOOD_BOX = {"size": [0.05, 0.1, 0.06], "pose": {"position": [0, 0, 0], "orientation": [0, 0, 0, 1]}}


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"box": {**GOOD_BOX, "size": [0.05, 0, 0.06]}}, "box.size"),
        ({"box": {**GOOD_BOX, "size": [0.05, -0.1, 0.06]}}, "box.size"),
        ({"box": {**GOOD_BOX, "size": [0.05, 0.1]}}, "box.size"),
        ({"box": {**GOOD_BOX, "pose": {"position": [0, 0, 0], "orientation": [0, 0, 0, 0]}}},
         "box.pose.orientation"),
        ({"box": {**GOOD_BOX, "pose": {"position": [0, 0, 0], "orientation": [0, 0, 1, 1]}}},
         "box.pose.orientation"),
        ({"box": GOOD_BOX, "support": {"normal": [0, 0, 0]}}, "support.normal"),
        ({"box": GOOD_BOX, "max_candidates": 0}, "max_candidates"),
        ({"box": GOOD_BOX, "max_candidates": 25}, "max_candidates"),
        ({"box": GOOD_BOX, "symmetric": "some"}, "symmetric"),
        ({"box": GOOD_BOX, "execution": {"force": -1}}, "execution.force"),
        ({}, "box"),
    ],
)  # fmt: skip
def test_bad_box_requests_name_the_field(
    shared_client: TestClient, body: dict[str, Any], field: str
) -> None:
    r = shared_client.post("/grasp/box", json=body)
    assert r.status_code == 422, r.json()
    assert r.json()["field"] is not None and r.json()["field"].startswith(field), r.json()


def test_non_finite_sizes_are_refused(shared_client: TestClient) -> None:
    import json

    body = json.dumps({"box": {**GOOD_BOX, "size": [0.05, float("nan"), 0.06]}}, allow_nan=True)
    r = shared_client.post("/grasp/box", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 422 and r.json()["field"].startswith("box.size")


@pytest.mark.parametrize(("size", "edge"), [([1e308, 1e308, 1e308], 0), ([0.03, 0.1, 1e307], 2)])
def test_overflowing_sizes_are_out_of_range_without_a_warning(
    shared_client: TestClient, recwarn: pytest.WarningsRecorder, size: list[float], edge: int
) -> None:
    # 1e308 mm is infinite: it answered "the box inf × inf × inf mm" and NumPy warned.
    r = shared_client.post("/grasp/box", json={"box": {**GOOD_BOX, "size": size}})
    assert r.status_code == 422, r.text
    body = r.json()
    assert body["error"] == "out_of_range" and body["field"] == "box.size", body
    assert body["message"].startswith(f"box.size[{edge}] must be at most 1000 m, got 1e+30")
    assert [str(w.message) for w in recwarn if issubclass(w.category, RuntimeWarning)] == []


def test_each_contact_is_the_fingertip_of_its_role(shared_client: TestClient) -> None:
    """The answer's contacts are keyed by the hand model's finger roles: each role's
    ``fingertip_centre`` is where the URDF puts the sphere of that role's finger, and its
    ``point`` is where that sphere touches the box: the thumb's on the thumb face, the other
    fingers' on the opposite face. A contact filed under another finger's role fails."""
    orientation = Rotation.from_euler("xyz", [0.3, -0.5, 1.1]).as_quat().tolist()
    box = {"size": [0.05, 0.1, 0.06], "pose": {"position": [0.1, -0.2, 0.3],
                                               "orientation": orientation}}  # fmt: skip
    r = shared_client.post("/grasp/box", json={"box": box, "max_candidates": 24,
                                               "symmetric": "all"})  # fmt: skip
    assert r.status_code == 200, r.json()
    candidates = r.json()["candidates"]
    assert len(candidates) >= 2
    box_pose = _pose(box["pose"]["position"], box["pose"]["orientation"])
    fingers = {f.role: f for f in hand_ref().model.fingers if f.role in FINGER_ROLES}
    assert sorted(fingers) == sorted(FINGER_ROLES)  # every role has its finger
    for c in candidates:
        answer = c["answer"]
        assert sorted(answer["contacts"]) == sorted(FINGER_ROLES)
        poses = _hand_in_world(
            answer["wrist"], answer["joints"]["name"], answer["postures"]["grasp"]["position"]
        )
        i = AXIS[c["box_axes"]["width"]]
        half = box["size"][i] / 2
        thumb_side = 1.0 if c["box_axes"]["thumb_face"][0] == "+" else -1.0
        for role, finger in fingers.items():
            tip = finger.tip
            assert tip is not None
            centre = (poses[tip.link] @ np.array([*tip.centre, 1.0]))[:3]
            contact = answer["contacts"][role]
            np.testing.assert_allclose(contact["fingertip_centre"], centre, atol=TOL, err_msg=role)
            side = thumb_side if role == "thumb" else -thumb_side
            point = np.asarray(contact["point"])
            in_box = (point - box_pose[:3, 3]) @ box_pose[:3, :3]
            assert in_box[i] == pytest.approx(side * half, abs=TOL), (role, c["box_axes"])
            outward = side * box_pose[:3, i]  # the normal of the face the fingertip is on
            np.testing.assert_allclose(point, centre - tip.radius * outward, atol=TOL, err_msg=role)
