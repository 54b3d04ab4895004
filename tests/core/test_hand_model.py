"""Hand models against their URDF through yourdfpy (tests/core/urdf_fk.py), per hand."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from service.core.hand.canonical import arrays_for, hand_arrays
from service.core.hand.model import HandModel, available_hands, link_names, load_hand, shipped_file
from service.core.hand.roles import FINGER_ROLES
from service.core.hand.urdf import urdf_from_hand
from service.core.kinematics.tree import link_poses_of
from tests.core import reference
from tests.core.hands import Hand, hand_under_test
from tests.core.urdf_fk import load_urdf_text, shipped_urdf_name


def _random_q(hand: Hand, n: int, seed: int, beyond: float = 0.0) -> np.ndarray:
    """(n, joints) angles within the URDF's limits (widened by ``beyond`` rad)."""
    rng = np.random.default_rng(seed)
    lim = np.array([hand.fk.limits(j) for j in hand.model.actuated_joint_names])
    lo, hi = lim[:, 0] - beyond, lim[:, 1] + beyond
    return lo + rng.random((n, lim.shape[0])) * (hi - lo)


def _box_key(link: str, size: np.ndarray, origin: np.ndarray) -> tuple[object, ...]:
    return (link, *np.round(size, 9), *np.round(origin[:3, :].ravel(), 9))


def test_the_shipped_hands() -> None:
    assert {"allegro_right", "allegro_left", "leap_right"} <= set(available_hands())
    for name in available_hands():
        assert shipped_urdf_name(name) in shipped_file(name, "mapping.json")


def test_json_round_trip(hand: Hand) -> None:
    text = hand.model.to_json()
    again = HandModel.from_json(text)
    assert again == hand.model
    assert again.to_json() == text


def test_shipped_model_is_its_urdf(shipped: Hand) -> None:
    """Joints, limits, root, collision boxes and tip spheres as yourdfpy reads the URDF."""
    model, fk = shipped.model, shipped.fk
    assert model.root_link == fk.root
    assert sorted(model.actuated_joint_names) == sorted(fk.actuated)
    for name in model.actuated_joint_names:
        spec = model.joint(name)
        assert (spec.lower, spec.upper) == pytest.approx(fk.limits(name))
        assert spec.child == fk.child(name)
        np.testing.assert_allclose(np.asarray(spec.axis) / np.linalg.norm(spec.axis), fk.axis(name))
    urdf_boxes = Counter(
        _box_key(b.link, b.size, b.origin) for b in reference.obstacle_boxes(model, fk)
    )
    model_boxes = Counter(
        _box_key(
            b.link,
            np.asarray(b.size),
            np.vstack(
                [
                    np.column_stack([Rotation.from_euler("xyz", b.rpy).as_matrix(), b.xyz]),
                    [0, 0, 0, 1],
                ]
            ),
        )
        for b in model.boxes
    )
    assert model_boxes == urdf_boxes
    spheres = {s.link: s for s in fk.spheres()}
    for role in FINGER_ROLES:
        tip = model.tip(role)
        assert tip.link in fk.links
        if tip.link in spheres:  # the URDF gives the fingertip sphere: the model takes it
            assert tip.radius == pytest.approx(spheres[tip.link].radius)
            np.testing.assert_allclose(tip.centre, spheres[tip.link].centre, atol=1e-12)


def test_compiled_fk_matches_the_urdf(hand: Hand) -> None:
    q = _random_q(hand, 12, seed=2, beyond=0.3)
    rot, pos = link_poses_of(hand.arrays.kin, q)
    names = link_names(hand.model)
    assert sorted(names) == sorted(hand.fk.links)
    for s in range(q.shape[0]):
        ref = hand.fk.poses(reference.joint_cfg(hand.model.actuated_joint_names, q[s]))
        for k, link in enumerate(names):
            np.testing.assert_allclose(rot[s, k], ref[link][:3, :3], atol=1e-12, err_msg=link)
            np.testing.assert_allclose(pos[s, k], ref[link][:3, 3], atol=1e-12, err_msg=link)


def test_urdf_export_reloads_to_the_same_link_poses(hand: Hand) -> None:
    exported = load_urdf_text(urdf_from_hand(hand.model))
    assert exported.root == hand.model.root_link
    assert sorted(exported.actuated) == sorted(hand.model.actuated_joint_names)
    for name in hand.model.actuated_joint_names:
        assert exported.limits(name) == pytest.approx(hand.fk.limits(name))
    for q in _random_q(hand, 6, seed=5):
        cfg = reference.joint_cfg(hand.model.actuated_joint_names, q)
        a, b = exported.poses(cfg), hand.fk.poses(cfg)
        for link in link_names(hand.model):
            np.testing.assert_allclose(a[link], b[link], atol=1e-12, err_msg=link)
    boxes = Counter(_box_key(b.link, b.size, b.origin) for b in exported.boxes())
    assert boxes == Counter(
        _box_key(b.link, b.size, b.origin) for b in reference.obstacle_boxes(hand.model, hand.fk)
    )
    spheres = {(s.link, round(s.radius, 12), *np.round(s.centre, 12)) for s in exported.spheres()}
    for role in FINGER_ROLES:
        tip = hand.model.tip(role)
        assert (tip.link, round(tip.radius, 12), *np.round(tip.centre, 12)) in spheres


def test_tip_frame_is_pad_side_and_tip_axis(hand: Hand) -> None:
    """HandArrays.tip_frame, re-derived through yourdfpy: the tip axis runs from the last
    flexion joint to the sphere centre, square to that joint's axis; a derived pad normal is
    where the centre moves when that joint turns positive; (pad, side, axis) right-handed."""
    model, fk = hand.model, hand.fk
    names = model.actuated_joint_names
    rest = model.rest_positions()
    poses = fk.poses(rest)
    for f, role in enumerate(FINGER_ROLES):
        finger = model.finger(role)
        tip = model.tip(role)
        frame = hand.arrays.tip_frame[f]
        np.testing.assert_allclose(frame.T @ frame, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)
        last = [
            j for j, fn in zip(finger.joints, finger.functions, strict=True) if fn == "flexion"
        ][-1]
        to_root = poses[tip.link][:3, :3]
        centre = (poses[tip.link] @ [*tip.centre, 1.0])[:3]
        joint = poses[fk.child(last)]
        axis = joint[:3, :3] @ fk.axis(last)
        along = centre - joint[:3, 3]
        along -= (along @ axis) * axis
        np.testing.assert_allclose(to_root @ frame[:, 2], along / np.linalg.norm(along), atol=1e-9)
        if tip.pad is None:
            turned = dict(rest, **{last: rest[last] + 1e-6})
            moved = (fk.poses(turned)[tip.link] @ [*tip.centre, 1.0])[:3] - centre
            np.testing.assert_allclose(
                to_root @ frame[:, 0], moved / np.linalg.norm(moved), atol=1e-5
            )
    assert len(names) == len(hand.arrays.limits)


def test_hand_arrays_refuses_a_bent_finger(shipped: Hand) -> None:
    model = shipped.model
    middle = model.finger("middle")
    second = [j for j, fn in zip(middle.joints, middle.functions, strict=True) if fn == "flexion"][
        1
    ]
    spec = model.joint(second)
    axis = np.asarray(spec.axis, dtype=float)
    tilt = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    tilted = Rotation.from_rotvec(0.1 * tilt / np.linalg.norm(tilt)).apply(axis).tolist()
    joints = tuple(
        replace(j, axis=(tilted[0], tilted[1], tilted[2])) if j.name == second else j
        for j in model.joints
    )
    bent = replace(model, joints=joints)
    with pytest.raises(ValueError, match="not parallel") as info:
        hand_arrays(bent)
    assert repr(middle.name) in str(info.value) and repr(second) in str(info.value)


def test_hand_arrays_refuses_a_thumb_whose_reference_joint_is_not_its_first(shipped: Hand) -> None:
    thumb = shipped.model.finger("thumb")
    moved = replace(shipped.model, reference_joint=thumb.joints[1])
    with pytest.raises(ValueError, match="thumb's first joint") as info:
        hand_arrays(moved)
    assert repr(thumb.joints[1]) in str(info.value)


def test_unknown_hand_is_a_key_error() -> None:
    with pytest.raises(KeyError, match="unknown hand"):
        load_hand("nope")
    with pytest.raises(KeyError, match="unknown hand"):
        shipped_file("nope", "model.json")
    with pytest.raises(KeyError, match="unknown hand"):
        arrays_for("nope")


def test_a_model_of_the_wrong_format_or_roles_is_refused(model: HandModel) -> None:
    data = model.as_dict()
    data["format"] = 1
    with pytest.raises(ValueError, match="format"):
        HandModel.from_dict(data)
    data = model.as_dict()
    data["fingers"][1]["role"] = "thumb"
    with pytest.raises(ValueError, match="exactly one"):
        HandModel.from_dict(data)


def test_the_made_hands_are_what_they_say() -> None:
    """The test-made hands (tests/core/made_hands.py), through yourdfpy on their URDFs."""
    base, big = hand_under_test("allegro_right"), hand_under_test("big_allegro_right")
    for q in _random_q(base, 4, seed=9):
        cfg = reference.joint_cfg(base.model.actuated_joint_names, q)
        a = base.fk.poses(cfg)
        b = big.fk.poses({"big_" + n: v for n, v in cfg.items()})
        for link, pose in a.items():
            np.testing.assert_allclose(b["big_" + link][:3, :3], pose[:3, :3], atol=1e-12)
            np.testing.assert_allclose(b["big_" + link][:3, 3], 1.25 * pose[:3, 3], atol=1e-12)
    leap, little = hand_under_test("leap_right"), hand_under_test("leap_right_little")
    assert [f.role for f in little.model.fingers] == [*FINGER_ROLES, "rest"]
    extra = set(little.fk.links) - set(leap.fk.links)
    assert extra and all(link.startswith("little_") for link in extra)
    assert any(b.link in extra for b in little.model.boxes)
    rest = little.model.rest_positions()
    assert any(rest[j] != 0.0 for j in little.model.finger("rest").joints)


def test_an_explicit_pad_normal_gives_the_derived_frame(shipped: Hand) -> None:
    """A declared TipSpec.pad (any part along the tip axis is dropped) gives the frame that
    the derived pad does, when it points the same way; the other way round flips pad and side."""
    model = shipped.model
    derived = shipped.arrays.tip_frame
    fingers = []
    for f in model.fingers:
        if f.tip is not None and f.role in FINGER_ROLES:
            k = FINGER_ROLES.index(f.role)
            pad = derived[k][:, 0] + 0.3 * derived[k][:, 2]
            f = replace(f, tip=replace(f.tip, pad=(pad[0], pad[1], pad[2])))
        fingers.append(f)
    declared = hand_arrays(replace(model, fingers=tuple(fingers))).tip_frame
    np.testing.assert_allclose(declared, derived, atol=1e-12)
    flipped = []
    for f in fingers:
        if f.tip is not None and f.tip.pad is not None:
            x, y, z = f.tip.pad
            f = replace(f, tip=replace(f.tip, pad=(-x, -y, -z)))
        flipped.append(f)
    turned = hand_arrays(replace(model, fingers=tuple(flipped))).tip_frame
    np.testing.assert_allclose(turned[:, :, 0], -derived[:, :, 0], atol=1e-12)
    np.testing.assert_allclose(turned[:, :, 1], -derived[:, :, 1], atol=1e-12)
    np.testing.assert_allclose(turned[:, :, 2], derived[:, :, 2], atol=1e-12)


def test_a_model_with_non_positive_execution_defaults_is_refused() -> None:
    import json

    from service.core.hand.model import HandModel, load_hand

    data = json.loads(load_hand("allegro_right").to_json())
    data["execution"]["stiffness"] = 0.0
    with pytest.raises(ValueError, match="execution stiffness"):
        HandModel.from_dict(data)
