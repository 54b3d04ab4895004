"""Executable answers over HTTP: every answer's postures, approach, execution parameters and
its region's physics checks, wired from the request (or the hand's defaults) to the answer.

The postures themselves are checked against an independent forward kinematics in
``tests/core/test_postures.py`` and in MuJoCo in ``tests/offline/test_physics.py``; here, that
the service answers them, in the frame asked, with the parameters asked.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

SIZE = {"height": 0.03, "width": 0.05}
POSE = {"position": [0.4, -0.2, 0.9], "orientation": [0.2, -0.4, 0.1, 0.8888194417315589]}


def _grasp(client: TestClient, **extra: Any) -> dict[str, Any]:
    r = client.post("/grasp", json={**SIZE, **extra})
    assert r.status_code == 200, r.json()
    return r.json()


def test_every_answer_has_three_postures_over_the_urdf_joints(shared_client: TestClient) -> None:
    answer = _grasp(shared_client)
    names = answer["joints"]["name"]
    postures = answer["postures"]
    assert set(postures) == {"pregrasp", "grasp", "squeeze"}
    for posture in postures.values():
        assert posture["name"] == names and len(posture["position"]) == len(names)
    assert postures["grasp"]["position"] == answer["joints"]["position"]
    pre, grasp, squeeze = (np.array(postures[k]["position"]) for k in ("pregrasp", "grasp",
                                                                        "squeeze"))  # fmt: skip
    assert np.abs(pre - grasp).max() > 0.01  # the fingers open
    assert 0 < np.abs(squeeze - grasp).max() < 0.5  # and press, by a posture error
    hand = shared_client.get(f"/hands/{answer['hand']}").json()
    limits = {j["name"]: (j["lower"], j["upper"]) for j in hand["joints"]}
    for q in (pre, squeeze):
        for name, value in zip(names, q, strict=True):
            lo, hi = limits[name]
            assert lo - 1e-9 <= value <= hi + 1e-9, name


def test_defaults_come_from_the_hand_and_a_request_overrides_each(
    shared_client: TestClient,
) -> None:
    answer = _grasp(shared_client)
    defaults = shared_client.get(f"/hands/{answer['hand']}").json()["execution"]
    used = answer["execution"]
    assert {k: used[k] for k in ("clearance", "force", "stiffness")} == defaults
    asked = _grasp(shared_client, execution={"force": 2 * defaults["force"]})["execution"]
    assert asked["force"] == 2 * defaults["force"]
    assert asked["clearance"] == defaults["clearance"]
    assert asked["stiffness"] == defaults["stiffness"]


def test_the_squeeze_is_linear_in_force_over_stiffness(shared_client: TestClient) -> None:
    base = _grasp(shared_client, execution={"force": 0.5, "stiffness": 2.0})
    double = _grasp(shared_client, execution={"force": 1.0, "stiffness": 2.0})
    stiff = _grasp(shared_client, execution={"force": 1.0, "stiffness": 4.0})
    grasp = np.array(base["postures"]["grasp"]["position"])
    hand = shared_client.get(f"/hands/{base['hand']}").json()
    limits = {j["name"]: (j["lower"], j["upper"]) for j in hand["joints"]}
    bounds = np.array([limits[n] for n in base["joints"]["name"]])

    def step(a: dict[str, Any]) -> np.ndarray:
        return np.array(a["postures"]["squeeze"]["position"]) - grasp

    def free(a: dict[str, Any]) -> np.ndarray:  # joints the squeeze did not stop at a limit
        q = np.array(a["postures"]["squeeze"]["position"])
        return (np.abs(q - bounds[:, 0]) > 1e-9) & (np.abs(q - bounds[:, 1]) > 1e-9)

    keep = free(base) & free(double) & free(stiff)
    assert keep.sum() >= len(keep) - 2
    np.testing.assert_allclose(step(double)[keep], 2 * step(base)[keep], atol=1e-12)
    np.testing.assert_allclose(step(stiff)[keep], step(base)[keep], atol=1e-12)
    for a in (base, double, stiff):
        assert a["execution"]["squeeze_clamped"] == (not free(a).all())


def test_a_larger_clearance_opens_further_and_retreats_further(shared_client: TestClient) -> None:
    near = _grasp(shared_client, execution={"clearance": 0.005})
    far = _grasp(shared_client, execution={"clearance": 0.02})
    assert near["execution"]["pregrasp_clearance"] >= 0.005 - 1e-6
    assert far["execution"]["pregrasp_clearance"] > near["execution"]["pregrasp_clearance"]
    grasp = np.array(near["postures"]["grasp"]["position"])
    opening = [np.abs(np.array(a["postures"]["pregrasp"]["position"]) - grasp).sum()
               for a in (near, far)]  # fmt: skip
    assert opening[1] > opening[0]
    assert far["approach"]["desired_distance"] > near["approach"]["desired_distance"]
    for a in (near, far):
        assert a["approach"]["desired_distance"] >= a["approach"]["min_distance"] > 0


def test_the_approach_ends_at_the_grasp_in_the_object_and_in_the_world_frame(
    shared_client: TestClient,
) -> None:
    local = _grasp(shared_client)
    world = _grasp(shared_client, object_pose=POSE)
    for a in (local, world):
        approach = a["approach"]
        start = np.array(approach["pregrasp_wrist"]["position"])
        end = start + approach["desired_distance"] * np.array(approach["direction"])
        np.testing.assert_allclose(end, a["wrist"]["position"], atol=1e-12)
        assert approach["pregrasp_wrist"]["orientation"] == a["wrist"]["orientation"]
        assert approach["pregrasp_wrist"]["frame"] == a["wrist"]["frame"]
    np.testing.assert_allclose(local["approach"]["direction"], [0, 0, -1], atol=1e-12)
    turn = Rotation.from_quat(POSE["orientation"])
    np.testing.assert_allclose(world["approach"]["direction"], turn.apply([0, 0, -1]), atol=1e-9)
    np.testing.assert_allclose(
        world["approach"]["pregrasp_wrist"]["position"],
        turn.apply(local["approach"]["pregrasp_wrist"]["position"]) + POSE["position"],
        atol=1e-9,
    )
    assert world["postures"] == local["postures"]  # joint space: the same in every frame


def test_each_answer_quotes_its_regions_physics_checks(shared_client: TestClient) -> None:
    answer = _grasp(shared_client)
    table = shared_client.get(f"/tables/{answer['table_version']}").json()
    region = table["physics"]["regions"][str(answer["region"])]
    assert answer["physics"] == {
        "held_fraction": region["held_fraction"],
        "directions": region["directions"],
        "samples": region["n"],
    }
    assert set(answer["physics"]["directions"]) == {"+x", "-x", "+y", "-y", "+z", "-z"}
    assert table["physics"]["n"] >= table["n_regions"]  # every region was checked
    optimal = _grasp(shared_client, method="optimal")
    assert optimal["physics"] is None  # not the table's grasp: nothing checked it
    assert table["physics"]["execution"] == {
        k: answer["execution"][k] for k in ("clearance", "force", "stiffness")
    }
    # A squeeze made with another force or stiffness was not what the build checked.
    softer = _grasp(shared_client, execution={"stiffness": 0.5})
    assert softer["physics"] is None and softer["region"] == answer["region"]
    nearer = _grasp(shared_client, execution={"clearance": 0.02})
    assert nearer["physics"] is None


def test_batch_items_take_their_own_execution(shared_client: TestClient) -> None:
    items = [
        {**SIZE},
        {**SIZE, "execution": {"force": 3.0}},
        {**SIZE, "execution": {"clearance": 0.02, "stiffness": 5.0}},
    ]
    r = shared_client.post("/grasp/batch", json={"items": items})
    assert r.status_code == 200
    for item, result in zip(items, r.json()["results"], strict=True):
        assert result["status"] == 200
        assert result["answer"] == shared_client.post("/grasp", json=item).json()
