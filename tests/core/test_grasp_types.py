"""The pinch and the tripod on every shipped hand, checked against yourdfpy's forward
kinematics of the hand's own URDF (tests/core/urdf_fk.py): the type's fingers on the faces,
the others at rest and clear of the object, and only the type's fingers in Q."""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import pytest

from service.api.wire import to_wire
from service.core.answer import grasp_answers
from service.core.hand.canonical import arrays_for_model
from service.core.hand.roles import FINGER_ROLES, GRASP_TYPES, THUMB, grasp_type
from service.core.postures.compute import many_postures
from service.core.search.optimal import optimal_configurations
from service.core.solve import ik
from service.core.solve.configurations import Configurations
from service.core.solve.quality import QualityParams, joint_quality
from tests.core import reference
from tests.core.hands import SHIPPED, Hand, hand_under_test

TIP_TOL = 1e-6  # m
# A die, a marker, a small box and a can's width: what a pinch or a tripod is for.
SIZES = [(0.01, 0.016), (0.01, 0.03), (0.02, 0.05), (0.03, 0.04), (0.015, 0.065)]
TYPES = ["pinch", "tripod"]


@pytest.fixture(scope="module", params=[(h, t) for h in SHIPPED for t in TYPES])
def solved(request: pytest.FixtureRequest) -> tuple[Hand, str, Configurations]:
    name, kind = request.param
    hand = hand_under_test(name)
    h = np.array([s[0] for s in SIZES])
    w = np.array([s[1] for s in SIZES])
    c = optimal_configurations(hand.model, h, w, kind=kind).configurations
    assert c.valid.sum() >= 3, f"{name} {kind}: {c.status}, valid {c.valid}, q {c.q}"
    return hand, kind, c


def _tips(hand: Hand, c: Configurations, s: int) -> np.ndarray:
    poses = hand.fk.poses(reference.joint_cfg(hand.model.actuated_joint_names, c.joints[s]))
    return reference.to_object(
        c.wrist_rotation[s], c.wrist_position[s], reference.tip_centres(hand.model, poses)
    )


def test_the_types_fingertips_are_on_the_faces_through_the_urdf(
    solved: tuple[Hand, str, Configurations],
) -> None:
    hand, kind, c = solved
    used = list(grasp_type(kind).used)
    r = reference.radii(hand.model)
    for s in np.flatnonzero(c.valid).tolist():
        tips = _tips(hand, c, s)
        target = reference.targets(c.widths[s], r)
        np.testing.assert_allclose(tips[used, 0], target[used, 0], atol=TIP_TOL)
        np.testing.assert_allclose(tips[used, 2], 0.0, atol=TIP_TOL)  # on the grasp plane
        opposed = grasp_type(kind).opposed
        assert abs(tips[opposed, 1]) < TIP_TOL  # the opposed finger on O's x axis
        pressing = list(grasp_type(kind).pressing)
        if grasp_type(kind).thumb_centred:  # the tripod's thumb faces its fingers' middle
            assert tips[THUMB, 1] == pytest.approx(tips[pressing, 1].mean(), abs=TIP_TOL)
            assert abs(tips[pressing[0], 1] - tips[pressing[1], 1]) > 0.01
        else:
            assert abs(tips[THUMB, 1]) < TIP_TOL
        np.testing.assert_allclose(c.tip_centres[s][used], tips[used], atol=1e-9)


def test_the_other_fingers_stay_at_rest_and_clear_of_the_object(
    solved: tuple[Hand, str, Configurations],
) -> None:
    hand, kind, c = solved
    model = hand.model
    names = model.actuated_joint_names
    idle = [role for f, role in enumerate(FINGER_ROLES) if f not in grasp_type(kind).used]
    assert idle
    links = {hand.fk.child(j) for role in idle for j in model.finger(role).joints}
    boxes = [b for b in reference.obstacle_boxes(model, hand.fk) if b.link in links]
    assert boxes
    for role in idle:
        finger = model.finger(role)
        for joint, rest in zip(finger.joints, finger.rest, strict=True):
            np.testing.assert_array_equal(c.joints[:, names.index(joint)], rest)
    for s in np.flatnonzero(c.valid).tolist():
        poses = hand.fk.poses(reference.joint_cfg(names, c.joints[s]))
        pts = reference.box_lattice(boxes, poses, c.wrist_rotation[s], c.wrist_position[s])
        inside = np.abs(pts[:, 0]) < c.widths[s] / 2
        # the object: the slab |x| < w/2 below its height (a finger over it must clear it)
        assert not (inside & (pts[:, 2] < c.heights[s])).any()


def test_only_the_types_fingers_are_scored(solved: tuple[Hand, str, Configurations]) -> None:
    hand, kind, c = solved
    model = hand.model
    names = model.actuated_joint_names
    decay = QualityParams().joint_decay
    for s in np.flatnonzero(c.valid).tolist():
        expected = 1.0
        for f in grasp_type(kind).used:
            for joint in model.finger(FINGER_ROLES[f]).joints:
                lo, hi = hand.fk.limits(joint)
                expected *= joint_quality(c.joints[s, names.index(joint)], lo, hi, decay)
        assert c.quality[s, 1] == pytest.approx(expected, rel=1e-12)


def test_the_postures_move_only_the_types_fingers(
    solved: tuple[Hand, str, Configurations],
) -> None:
    hand, kind, c = solved
    model = hand.model
    names = model.actuated_joint_names
    v = np.flatnonzero(c.valid)
    batch = many_postures(model, c.rows[v], c.heights[v], c.widths[v], model.execution, kind)
    for f, role in enumerate(FINGER_ROLES):
        cols = [names.index(j) for j in model.finger(role).joints]
        for k in range(v.size):
            moved = np.abs(batch[k].squeeze - np.asarray(batch[k].grasp))[cols].max()
            opened = np.abs(batch[k].pregrasp - np.asarray(batch[k].grasp))[cols].max()
            if f in grasp_type(kind).used:
                assert moved > 0.0  # it presses
            else:
                assert moved == 0.0 and opened == 0.0


def test_an_answer_names_its_type_and_lists_its_fingers(
    solved: tuple[Hand, str, Configurations],
) -> None:
    hand, kind, c = solved
    v = np.flatnonzero(c.valid)[:1]
    sub = Configurations(c.heights[v], c.widths[v], c.rows[v])
    wire = to_wire(grasp_answers(hand.model, sub, method="optimal", kind=kind)[0])
    roles = list(grasp_type(kind).used_roles)
    assert wire["grasp_type"] == kind and wire["roles"] == roles and wire["valid"]
    assert list(cast(dict[str, Any], wire["contacts"])) == roles
    assert list(cast(dict[str, Any], wire["virtual_joints"]["fingertips"])) == roles


def test_the_planar_type_is_the_papers_grasp_unchanged() -> None:
    hand = hand_under_test(SHIPPED[0])
    default = optimal_configurations(hand.arrays, [0.03], [0.05]).configurations
    planar = optimal_configurations(hand.model, [0.03], [0.05], kind="planar").configurations
    np.testing.assert_array_equal(default.rows, planar.rows)
    assert set(GRASP_TYPES) >= {"pinch", "tripod", "planar"}


def test_a_refusal_names_the_types_fingers() -> None:
    model = hand_under_test(SHIPPED[0]).model
    arrays = arrays_for_model(model, "pinch")
    c = optimal_configurations(arrays, [0.01], [0.5]).configurations  # far too wide
    assert not c.valid[0] and c.status[0] != ik.OK
    wire = grasp_answers(model, c, method="optimal", kind="pinch")[0]
    assert "middle" not in wire.status and "ring" not in wire.status
