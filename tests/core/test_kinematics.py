"""The compiled forward kinematics of the whole joint tree (service/core/kinematics/tree.py), over
every shipped and test-made hand, against yourdfpy's reading of the hand's URDF
(tests/core/urdf_fk.py)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from service.core.hand.model import HandModel
from service.core.hand.roles import FINGER_ROLES
from service.core.kinematics.tree import (
    HandKinematics,
    collision_geometry,
    forward_kinematics,
    in_frame,
    kinematics_for,
    link_poses,
    lowest_above,
    point_jacobian,
    update_links,
)
from tests.core import reference
from tests.core.hands import Hand

SAMPLES = 8
POSE_TOL = 1e-12  # m, and rad on rotation entries: the same arithmetic, rounded differently


def _random_joints(hand: Hand, n: int, seed: int = 0) -> np.ndarray:
    names = hand.model.actuated_joint_names
    lim = np.array([hand.fk.limits(name) for name in names])
    rng = np.random.default_rng(seed)
    return lim[:, 0] + rng.random((n, len(names))) * (lim[:, 1] - lim[:, 0])


def _urdf_poses(hand: Hand, q: np.ndarray) -> dict[str, np.ndarray]:
    """yourdfpy's link poses, re-expressed in the model's root link's frame."""
    poses = hand.fk.poses(reference.joint_cfg(hand.model.actuated_joint_names, q.tolist()))
    to_root = np.linalg.inv(poses[hand.model.root_link])
    return {name: to_root @ pose for name, pose in poses.items()}


def _random_wrist(seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    return Rotation.random(random_state=seed).as_matrix(), rng.normal(0.0, 0.1, 3)


def test_link_poses_match_the_urdf(hand: Hand) -> None:
    kin = kinematics_for(hand.model)
    assert kin.links[0] == hand.model.root_link
    assert list(kin.joints) == hand.model.actuated_joint_names
    for q in _random_joints(hand, SAMPLES):
        rot, pos = forward_kinematics(hand.model, q)
        urdf = _urdf_poses(hand, q)
        for k, link in enumerate(kin.links):
            np.testing.assert_allclose(rot[k], urdf[link][:3, :3], atol=POSE_TOL, err_msg=link)
            np.testing.assert_allclose(pos[k], urdf[link][:3, 3], atol=POSE_TOL, err_msg=link)


def test_batch_is_the_single_form_per_row(hand: Hand) -> None:
    """A (2, 4, n) batch: entry [a, b] is the poses of q[a, b], by the single-vector kernel
    ``link_poses`` run on that vector alone (not through the batch's loop and reshapes) and by
    yourdfpy; a row shifted, repeated or reshaped in the wrong order fails."""
    kin = kinematics_for(hand.model)
    n_links = len(kin.links)
    q = _random_joints(hand, SAMPLES, seed=1).reshape(2, SAMPLES // 2, -1)
    rot, pos = forward_kinematics(hand.model, q)
    assert rot.shape == (*q.shape[:-1], n_links, 3, 3)
    assert pos.shape == (*q.shape[:-1], n_links, 3)
    one_rot, one_pos = np.empty((n_links, 3, 3)), np.empty((n_links, 3))
    for row in np.ndindex(q.shape[:-1]):
        link_poses(np.ascontiguousarray(q[row]), kin.arrays, one_rot, one_pos)
        np.testing.assert_array_equal(rot[row], one_rot, err_msg=str(row))
        np.testing.assert_array_equal(pos[row], one_pos, err_msg=str(row))
        urdf = _urdf_poses(hand, q[row])
        for k, link in enumerate(kin.links):
            at = f"{row} {link}"
            np.testing.assert_allclose(rot[row][k], urdf[link][:3, :3], atol=POSE_TOL, err_msg=at)
            np.testing.assert_allclose(pos[row][k], urdf[link][:3, 3], atol=POSE_TOL, err_msg=at)


def test_updating_a_fingers_links_matches_the_full_pass(hand: Hand) -> None:
    model = hand.model
    kin = kinematics_for(model)
    names = model.actuated_joint_names
    before, after = _random_joints(hand, 2, seed=6)
    rot, pos = forward_kinematics(model, before)
    for finger in model.fingers:
        moved = before.copy()
        chain = [names.index(n) for n in finger.joints]
        moved[chain] = after[chain]
        first = kin.link(model.joint(finger.joints[0]).child)
        below = [k for k in range(len(kin.links)) if _descends(kin, k, first)]
        rot_f, pos_f = rot.copy(), pos.copy()
        update_links(moved, kin.arrays, np.array([*below, -1, 0]), rot_f, pos_f)
        full_rot, full_pos = forward_kinematics(model, moved)
        np.testing.assert_allclose(rot_f, full_rot, atol=1e-15)
        np.testing.assert_allclose(pos_f, full_pos, atol=1e-15)


def _descends(kin: HandKinematics, link: int, ancestor: int) -> bool:
    while link >= 0 and link != ancestor:
        link = int(kin.arrays.link_parent[link])
    return link == ancestor


def test_collision_geometry_sits_where_the_urdf_puts_it(hand: Hand) -> None:
    model = hand.model
    for s, q in enumerate(_random_joints(hand, 3, seed=2)):
        wrist_rot, wrist_pos = _random_wrist(s)
        geometry = collision_geometry(model, q, wrist_rot, wrist_pos)
        urdf = _urdf_poses(hand, q)
        assert geometry.box_link == tuple(b.link for b in model.boxes)
        for b, box in enumerate(model.boxes):
            origin = np.eye(4)
            origin[:3, :3] = Rotation.from_euler("xyz", box.rpy).as_matrix()
            origin[:3, 3] = box.xyz
            pose = urdf[box.link] @ origin
            np.testing.assert_allclose(
                geometry.box_centre[b], wrist_rot @ pose[:3, 3] + wrist_pos, atol=1e-12
            )
            np.testing.assert_allclose(geometry.box_rot[b], wrist_rot @ pose[:3, :3], atol=1e-12)
            np.testing.assert_allclose(geometry.box_half[b], np.asarray(box.size) / 2)
        # the four grasping fingers' spheres first, in FINGER_ROLES order
        assert geometry.sphere_finger[:4] == tuple(model.finger(r).name for r in FINGER_ROLES)
        centres = reference.to_object(wrist_rot, wrist_pos, reference.tip_centres(model, urdf))
        np.testing.assert_allclose(geometry.sphere_centre[:4], centres, atol=1e-12)
        np.testing.assert_allclose(geometry.sphere_radius[:4], reference.radii(model))


def test_lowest_point_above_a_plane_is_the_lowest_urdf_corner_or_sphere(hand: Hand) -> None:
    """``lowest_above`` (one compiled pass per joint vector) against every corner of every
    collision box and every fingertip sphere placed through yourdfpy."""
    model = hand.model
    qs = _random_joints(hand, 4, seed=5)
    rng = np.random.default_rng(5)
    normals = rng.normal(size=(len(qs), 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.normal(0.0, 0.05, len(qs))
    got = lowest_above(model, qs, normals, offsets)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) / 2
    for c, q in enumerate(qs):
        urdf = _urdf_poses(hand, q)
        heights = []
        for box in model.boxes:
            origin = np.eye(4)
            origin[:3, :3] = Rotation.from_euler("xyz", box.rpy).as_matrix()
            origin[:3, 3] = box.xyz
            pose = urdf[box.link] @ origin
            points = (corners * np.asarray(box.size)) @ pose[:3, :3].T + pose[:3, 3]
            heights += (points @ normals[c]).tolist()
        centres = reference.tip_centres(model, urdf)
        heights += (centres @ normals[c] - reference.radii(model)).tolist()
        assert got[c] == pytest.approx(min(heights) - offsets[c], abs=1e-12)


def test_the_urdf_boxes_are_the_models(shipped: Hand) -> None:
    """Every ``<box>`` collision of a shipped URDF is one of the model's boxes, placed alike."""
    q = _random_joints(shipped, 1, seed=3)[0]
    geometry = collision_geometry(shipped.model, q)
    urdf = _urdf_poses(shipped, q)
    for box in shipped.fk.boxes():
        pose = urdf[box.link] @ box.origin
        distance = np.linalg.norm(geometry.box_centre - pose[:3, 3], axis=1)
        b = int(np.argmin(distance))
        assert distance[b] < 1e-12 and geometry.box_link[b] == box.link
        np.testing.assert_allclose(2 * geometry.box_half[b], box.size, atol=1e-12)


def test_batch_geometry_and_frames_broadcast(shipped: Hand) -> None:
    q = _random_joints(shipped, 4, seed=4)
    wrists = [_random_wrist(s) for s in range(4)]
    rots = np.array([w[0] for w in wrists])
    poss = np.array([w[1] for w in wrists])
    batch = collision_geometry(shipped.model, q, rots, poss)
    for s in range(4):
        one = collision_geometry(shipped.model, q[s], rots[s], poss[s])
        np.testing.assert_allclose(batch.box_centre[s], one.box_centre, atol=1e-15)
        np.testing.assert_allclose(batch.sphere_centre[s], one.sphere_centre, atol=1e-15)
    rot, pos = forward_kinematics(shipped.model, q[0])
    placed_rot, placed_pos = in_frame(rot, pos, rots[0], poss[0])
    np.testing.assert_allclose(placed_rot, rots[0] @ rot, atol=1e-15)
    np.testing.assert_allclose(placed_pos, pos @ rots[0].T + poss[0], atol=1e-15)


def test_point_jacobian_is_the_urdf_finite_difference(shipped: Hand) -> None:
    model = shipped.model
    kin = kinematics_for(model)
    names = model.actuated_joint_names
    q = _random_joints(shipped, 1, seed=5)[0]
    rot, pos = forward_kinematics(model, q)
    eps = 1e-6
    for role in FINGER_ROLES:
        tip = model.tip(role)
        link = kin.link(tip.link)
        point = rot[link] @ np.asarray(tip.centre) + pos[link]
        # the finger's joints, then none (-1), then another finger's first joint
        other = model.finger("index" if role == "thumb" else "thumb").joints[0]
        joints = np.array([names.index(n) for n in model.finger(role).joints] + [-1])
        joints = np.append(joints, names.index(other))
        jac = np.empty((3, joints.size))
        point_jacobian(kin.arrays, rot, pos, link, point, joints, jac)
        for c, j in enumerate(joints[:-2]):
            moved = []
            for step in (eps, -eps):
                dq = q.copy()
                dq[j] += step
                pose = _urdf_poses(shipped, dq)[tip.link]
                moved.append(pose[:3, :3] @ np.asarray(tip.centre) + pose[:3, 3])
            np.testing.assert_allclose(jac[:, c], (moved[0] - moved[1]) / (2 * eps), atol=1e-8)
        np.testing.assert_array_equal(jac[:, -2:], 0.0)


def test_the_arrays_are_cached_on_the_model_object(model: HandModel) -> None:
    first = kinematics_for(model)
    assert kinematics_for(model) is first
    copy = replace(model)
    assert copy == model  # equality ignores the cache
    assert kinematics_for(copy) is not first
    assert kinematics_for(copy).links == first.links


def test_bad_input_is_refused(model: HandModel) -> None:
    with pytest.raises(ValueError, match="16 angles"):
        forward_kinematics(model, np.zeros(3))
    with pytest.raises(ValueError, match="16 angles"):
        forward_kinematics(model, np.zeros((2, 15)))
    with pytest.raises(KeyError, match="no link"):
        kinematics_for(model).link("no_such_link")
