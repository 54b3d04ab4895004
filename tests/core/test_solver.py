"""Steps (i)–(viii) over every shipped hand and every hand made for the tests, checked against
yourdfpy's forward kinematics of the hand's URDF (tests/core/urdf_fk.py), not the project's."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import dataclass, replace
from typing import Any, cast

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from service.api.wire import to_wire
from service.core.answer import Pose
from service.core.grasp import Refusal, optimal_grasp
from service.core.hand.canonical import PARALLEL_TOL, hand_arrays
from service.core.hand.roles import FINGER_ROLES, REST_ROLE
from service.core.hand.urdf import urdf_from_hand
from service.core.search.optimal import (
    SearchParams,
    SearchResult,
    initial_references,
    optimal_configurations,
)
from service.core.solve import ik, layout
from service.core.solve.configurations import Configurations, solve_configurations
from service.core.solve.quality import QualityParams, height_quality, joint_quality, tip_quality
from tests.core import reference
from tests.core.hands import SHIPPED, Hand, hand_under_test
from tests.core.urdf_fk import load_urdf_text

# Sizes (height, width) tried per hand; the kinematic checks use those the search finds valid.
CANDIDATES = [
    (0.03, 0.05),
    (0.01, 0.04),
    (0.04, 0.06),
    (0.02, 0.07),
    (0.05, 0.035),
    (0.01, 0.08),
    (0.015, 0.06),
]
MIN_VALID = 3
TIP_TOL = 1e-6  # m: fingertip centres on their targets
SAME_TOL = 1e-9  # m or rad: the core's reported value against the reference's


@dataclass(frozen=True)
class Solved:
    hand: Hand
    result: SearchResult
    valid: np.ndarray  # indices of the candidates the search finds valid

    @property
    def configs(self) -> Configurations:
        return self.result.configurations


@pytest.fixture(scope="module")
def solved(hand: Hand) -> Solved:
    h = np.array([s[0] for s in CANDIDATES])
    w = np.array([s[1] for s in CANDIDATES])
    result = optimal_configurations(hand.arrays, h, w)
    valid = np.flatnonzero(result.configurations.valid)
    assert valid.size >= MIN_VALID, (
        f"{hand.name}: only {valid.size} of {CANDIDATES} valid: "
        f"{result.configurations.status}, q={result.configurations.q}"
    )
    return Solved(hand, result, valid)


def _poses(hand: Hand, c: Configurations, s: int) -> dict[str, np.ndarray]:
    return hand.fk.poses(reference.joint_cfg(hand.model.actuated_joint_names, c.joints[s]))


def _near_optimal(solved: Solved) -> Configurations:
    """The valid optima plus configurations at random reference points near them."""
    c = solved.configs
    v = solved.valid
    rng = np.random.default_rng(3)
    refs = np.concatenate(
        [c.reference_points[v], c.reference_points[v] + rng.normal(0, 0.004, (v.size, 3))]
    )
    h = np.concatenate([c.heights[v], c.heights[v]])
    w = np.concatenate([c.widths[v], c.widths[v]])
    return solve_configurations(solved.hand.arrays, h, w, refs)


# --------------------------------------------------------------------------- kinematics


def test_fingertip_centres_are_on_their_targets_through_the_urdf(solved: Solved) -> None:
    hand = solved.hand
    c = _near_optimal(solved)
    r = reference.radii(hand.model)
    checked = 0
    for s in np.flatnonzero(c.status == ik.OK).tolist():
        tips = reference.to_object(
            c.wrist_rotation[s],
            c.wrist_position[s],
            reference.tip_centres(hand.model, _poses(hand, c, s)),
        )
        target = reference.targets(c.widths[s], r)
        np.testing.assert_allclose(tips[:, [0, 2]], target[:, [0, 2]], atol=TIP_TOL)
        np.testing.assert_allclose(tips[[0, 2], 1], 0.0, atol=TIP_TOL)  # thumb and middle at y=0
        np.testing.assert_allclose(c.tip_centres[s], tips, atol=SAME_TOL)
        checked += 1
    assert checked >= solved.valid.size + 1


def test_contacts_are_the_sphere_points_toward_the_object(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    r = reference.radii(hand.model)
    for s in solved.valid:
        centres = reference.to_object(
            c.wrist_rotation[s],
            c.wrist_position[s],
            reference.tip_centres(hand.model, _poses(hand, c, s)),
        )
        contacts = centres + r[:, None] * reference.contact_normals()
        np.testing.assert_allclose(c.contacts[s], contacts, atol=SAME_TOL)
        half = c.widths[s] / 2
        np.testing.assert_allclose(contacts[:, 0], [-half, half, half, half], atol=TIP_TOL)
        np.testing.assert_allclose(contacts[:, 2], 0.0, atol=TIP_TOL)  # on the grasp plane


def test_reference_point_is_the_reference_joints_origin(solved: Solved) -> None:
    hand = solved.hand
    c = _near_optimal(solved)
    child = hand.fk.child(hand.model.reference_joint)
    for s in np.flatnonzero(c.status == ik.OK).tolist():
        origin = _poses(hand, c, s)[child][:3, 3]
        np.testing.assert_allclose(
            c.wrist_rotation[s] @ origin + c.wrist_position[s], c.reference_points[s], atol=SAME_TOL
        )


def test_fingertip_virtual_joints_from_the_urdf_tip_rotation(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    (lo11, hi11), (lo12, hi12) = hand.model.tip_ranges
    for s in solved.valid:
        angles = reference.tip_angles(
            hand.model, _poses(hand, c, s), hand.arrays.tip_frame, c.wrist_rotation[s]
        )
        np.testing.assert_allclose(c.tip_angles[s], angles, atol=SAME_TOL)
        tol = ik.LIMIT_TOL
        assert ((lo11 - tol <= angles[:, 0]) & (angles[:, 0] <= hi11 + tol)).all()
        assert ((lo12 - tol <= angles[:, 1]) & (angles[:, 1] <= hi12 + tol)).all()


def test_held_joints_at_rest_and_every_angle_within_its_urdf_limits(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    names = hand.model.actuated_joint_names
    held = [
        (names.index(j), rest)
        for f in hand.model.fingers
        for j, fn, rest in zip(f.joints, f.functions, f.rest, strict=True)
        if f.role == REST_ROLE or (f.role != "thumb" and fn != "flexion")
    ]
    assert held, "every hand here holds some joint at rest"
    for k, rest in held:
        np.testing.assert_array_equal(c.joints[:, k], rest)
    limits = np.array([hand.fk.limits(n) for n in names])
    for s in solved.valid:
        q = c.joints[s]
        outside = [
            f"{n}={a:.6f} not in [{lo:.6f}, {hi:.6f}]"
            for n, a, (lo, hi) in zip(names, q, limits, strict=True)
            if not lo - ik.LIMIT_TOL <= a <= hi + ik.LIMIT_TOL
        ]
        assert not outside, outside
        assert c.within_limits[s]


def test_allowed_height_is_the_exact_lowest_point_of_the_boxes_over_the_object(
    solved: Solved,
) -> None:
    hand = solved.hand
    c = solved.configs
    boxes = reference.obstacle_boxes(hand.model, hand.fk)
    assert boxes
    for s in solved.valid:
        poses = _poses(hand, c, s)
        rot, pos = c.wrist_rotation[s], c.wrist_position[s]
        half = c.widths[s] / 2
        lowest = reference.lowest_box_point(boxes, poses, rot, pos, half)
        expected = min(max(lowest, 0.0), 1.0)  # none over the object: reported as 1 m
        assert c.allowed_height[s] == pytest.approx(expected, abs=SAME_TOL)
        # an independent lattice of points in every box: none inside the claimed free slab
        pts = reference.box_lattice(boxes, poses, rot, pos)
        over = pts[np.abs(pts[:, 0]) <= half]
        if over.size:
            assert over[:, 2].min() >= c.allowed_height[s] - SAME_TOL
        assert c.allowed_height[s] >= c.heights[s] - ik.HEIGHT_TOL  # valid: the object fits


def test_the_answer_through_the_urdf(solved: Solved) -> None:
    """The core entry's answer (names, positions, the wrist quaternion, in the caller's world
    frame) put into yourdfpy puts the fingertips on the object's faces."""
    hand = solved.hand
    s = int(solved.valid[0])
    h, w = solved.configs.heights[s], solved.configs.widths[s]
    world = Rotation.from_euler("xyz", [0.3, -0.2, 1.1])
    pose = Pose.from_position_quaternion([0.4, -0.1, 0.7], world.as_quat().tolist())
    found = optimal_grasp(hand.model, None, h, w, QualityParams(), pose=pose)
    assert not isinstance(found, Refusal), found
    answer = to_wire(found)
    assert answer["valid"] and answer["within_limits"] and answer["method"] == "optimal"
    assert answer["wrist"]["frame"] == "world" and answer["wrist"]["link"] == hand.fk.root
    names, positions = answer["joints"]["name"], answer["joints"]["position"]
    assert sorted(names) == sorted(hand.fk.actuated) and len(positions) == len(names)
    poses = hand.fk.poses(reference.joint_cfg(names, positions))
    wrist_rot = Rotation.from_quat(answer["wrist"]["orientation"]).as_matrix()
    wrist_pos = np.array(answer["wrist"]["position"])
    tips_world = reference.to_object(wrist_rot, wrist_pos, reference.tip_centres(hand.model, poses))
    # back into O by the object's pose
    rot_o = np.array(pose.rot).reshape(3, 3)
    tips = (tips_world - np.array(pose.pos)) @ rot_o
    target = reference.targets(w, reference.radii(hand.model))
    np.testing.assert_allclose(tips[:, [0, 2]], target[:, [0, 2]], atol=TIP_TOL)
    np.testing.assert_allclose(tips[[0, 2], 1], 0.0, atol=TIP_TOL)
    contacts = cast(dict[str, Any], answer["contacts"])
    for f, role in enumerate(FINGER_ROLES):
        np.testing.assert_allclose(contacts[role]["fingertip_centre"], tips_world[f], atol=SAME_TOL)
    ref_origin = poses[hand.fk.child(hand.model.reference_joint)][:3, 3]
    np.testing.assert_allclose(
        answer["reference_point"], wrist_rot @ ref_origin + wrist_pos, atol=SAME_TOL
    )
    for name, q in zip(names, positions, strict=True):
        lo, hi = hand.fk.limits(name)
        assert lo - ik.LIMIT_TOL <= q <= hi + ik.LIMIT_TOL, name


def test_rules_the_solver_applies(solved: Solved) -> None:
    """Equal flexion (signs from the URDF's axes), the wrist's Θ_H-6 = 0, a proper rotation."""
    hand = solved.hand
    c = solved.configs
    names = hand.model.actuated_joint_names
    for s in solved.valid:
        poses = _poses(hand, c, s)
        for role in FINGER_ROLES:
            f = hand.model.finger(role)
            flex = [j for j, fn in zip(f.joints, f.functions, strict=True) if fn == "flexion"]
            signs = reference.flexion_signs(hand.fk, poses, flex)
            canonical = signs * c.joints[s, [names.index(j) for j in flex]]
            equal = canonical if role in ("thumb", "middle") else canonical[1:]
            np.testing.assert_allclose(equal, equal[0], atol=1e-12, err_msg=role)
    np.testing.assert_allclose(c.wrist_angles[:, 2], 0.0)
    rot = c.wrist_rotation[solved.valid]
    np.testing.assert_allclose(
        np.einsum("nij,nkj->nik", rot, rot), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)


# --------------------------------------------------------------------------- quality, search


def test_quality_is_the_product_of_its_factors(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    p = QualityParams()
    names = hand.model.actuated_joint_names
    scored = [names.index(j) for f in hand.model.grasping_fingers for j in f.joints]
    (lo11, hi11), (lo12, hi12) = hand.model.tip_ranges
    for s in range(c.n):
        q_hand = np.prod(
            [
                joint_quality(c.joints[s, j], *hand.fk.limits(names[j]), p.joint_decay)
                for j in scored
            ]
        )
        q_tips = np.prod(
            [tip_quality(a, lo11, hi11, p.tip_decay) for a in c.tip_angles[s, :, 0]]
            + [tip_quality(a, lo12, hi12, p.tip_decay) for a in c.tip_angles[s, :, 1]]
        )
        q_h = height_quality(c.allowed_height[s], c.heights[s], p.height_decay)
        assert c.quality[s, 1] == pytest.approx(q_hand)
        assert c.quality[s, 2] == pytest.approx(q_tips)
        assert c.quality[s, 3] == pytest.approx(q_h)
        assert c.q[s] == pytest.approx(q_hand * q_tips * q_h)


def test_unreachable_targets_score_zero(hand: Hand) -> None:
    far = solve_configurations(
        hand.arrays, [0.03, 0.03], [0.05, -1.0], [[0.0, 0.0, 1.0], [0, 0, 0.1]]
    )
    assert far.status[0] == ik.OPPOSED_UNREACHABLE
    assert far.status[1] == ik.BAD_INPUT
    np.testing.assert_array_equal(far.q, 0.0)
    assert not far.valid.any()
    assert far.rows.shape == (2, layout.row_size(len(hand.model.actuated_joint_names)))


def test_batch_equals_one_at_a_time(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    for s in solved.valid:
        alone = optimal_configurations(hand.arrays, [c.heights[s]], [c.widths[s]])
        np.testing.assert_array_equal(alone.configurations.rows[0], c.rows[s])
    rng = np.random.default_rng(4)
    refs = c.reference_points + rng.normal(0, 0.003, c.reference_points.shape)
    batch = solve_configurations(hand.arrays, c.heights, c.widths, refs)
    for s in range(c.n):
        one = solve_configurations(hand.model, [c.heights[s]], [c.widths[s]], refs[s])
        np.testing.assert_array_equal(one.rows[0], batch.rows[s])


def test_greedy_search_ends_where_no_neighbour_is_better(solved: Solved) -> None:
    hand = solved.hand
    c = solved.configs
    search = SearchParams()
    for s in range(c.n):
        step = solved.result.final_step[s]
        assert step == pytest.approx(search.last_step)
        best = c.reference_points[s]
        neighbours = np.array([best + sign * step * e for e in np.eye(3) for sign in (-1, 1)])
        around = solve_configurations(
            hand.arrays, np.full(6, c.heights[s]), np.full(6, c.widths[s]), neighbours
        )
        assert (around.valid <= c.valid[s]).all()
        assert (around.q[around.valid == c.valid[s]] <= c.q[s]).all()
        assert solved.result.evaluations[s] > 6


def test_step_i_lies_above_the_grasp_plane_in_the_xz_plane(hand: Hand) -> None:
    refs = initial_references(hand.arrays, [0.02, 0.05, 0.08])
    assert (refs[:, 2] > 0).all()
    np.testing.assert_array_equal(refs[:, 1], 0.0)
    assert (np.abs(refs[:, 0]) < 0.15).all()


def test_papers_fig10_case_runs_and_reports_its_allowed_height() -> None:
    # width 80 mm, height 100 mm: the MA-I grasps it; the smaller Allegro cannot leave 100 mm
    res = optimal_configurations("allegro_right", [0.100], [0.080])
    c = res.configurations
    assert c.status[0] == ik.OK
    assert 0.0 < c.allowed_height[0] < 0.100
    assert not c.valid[0]
    lower = optimal_configurations("allegro_right", [0.010], [0.080]).configurations
    assert lower.valid[0] and lower.allowed_height[0] >= 0.010


def test_an_ungraspable_size_is_a_refusal(hand: Hand) -> None:
    answer = optimal_grasp(hand.model, None, 0.05, 0.2, QualityParams())
    assert isinstance(answer, Refusal) and answer.reason == "no_valid_configuration"
    assert "cannot be grasped" in answer.message


# --------------------------------------------------------------------------- the CLI


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "offline", "solve", *args],
        capture_output=True,
        text=True,
        check=False,
    )


@pytest.mark.parametrize("name", SHIPPED)
def test_cli_solve_prints_an_answer_on_the_urdf(name: str) -> None:
    hand = hand_under_test(name)
    ok = _cli("--hand", name, "--height", "0.03", "--width", "0.05", "--json")
    assert ok.returncode == 0, ok.stderr
    answer = json.loads(ok.stdout)
    assert answer["valid"] and answer["method"] == "optimal" and answer["hand"] == name
    names, positions = answer["joints"]["name"], answer["joints"]["position"]
    assert names == hand.model.actuated_joint_names and sorted(names) == sorted(hand.fk.actuated)
    poses = hand.fk.poses(reference.joint_cfg(names, positions))
    rot = Rotation.from_quat(answer["wrist"]["orientation"]).as_matrix()
    tips = reference.to_object(
        rot, np.array(answer["wrist"]["position"]), reference.tip_centres(hand.model, poses)
    )
    target = reference.targets(0.05, reference.radii(hand.model))
    np.testing.assert_allclose(tips[:, [0, 2]], target[:, [0, 2]], atol=TIP_TOL)


def test_cli_solve_refuses_ungraspable_sizes() -> None:
    bad = _cli("--height", "0.1", "--width", "0.08")
    assert bad.returncode == 3
    assert "ungraspable" in bad.stderr


# --------------------------------------------------------------------------- tolerances


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("tilt_rad", [1e-3, 5e-7])
def test_a_nearly_parallel_flexion_axis_is_refused_or_solved_exactly(
    name: str, tilt_rad: float
) -> None:
    """hand_arrays treats flexion axes within PARALLEL_TOL (1e-5 rad) of parallel as parallel:
    the middle finger's second flexion axis turned by 1 mrad is refused ("not parallel"); turned
    by 0.5 µrad it is accepted, and its fingertips must still reach their targets."""
    base = hand_under_test(name).model
    middle = base.finger("middle")
    second = [j for j, fn in zip(middle.joints, middle.functions, strict=True) if fn == "flexion"][
        1
    ]
    axis = np.asarray(base.joint(second).axis, dtype=float)
    tilt = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
    a = Rotation.from_rotvec(tilt_rad * tilt / np.linalg.norm(tilt)).apply(axis).tolist()
    joints = tuple(
        replace(j, axis=(a[0], a[1], a[2])) if j.name == second else j for j in base.joints
    )
    model = replace(base, name=f"{name}_tilted", joints=joints)
    if tilt_rad > PARALLEL_TOL:
        with pytest.raises(ValueError, match="not parallel"):
            hand_arrays(model)
        return
    arrays = hand_arrays(model)
    fk = load_urdf_text(urdf_from_hand(model))
    h = np.array([s[0] for s in CANDIDATES[:3]])
    w = np.array([s[1] for s in CANDIDATES[:3]])
    c = optimal_configurations(arrays, h, w).configurations
    assert (c.status == ik.OK).any()
    for s in np.flatnonzero(c.status == ik.OK).tolist():
        poses = fk.poses(reference.joint_cfg(model.actuated_joint_names, c.joints[s]))
        tips = reference.to_object(
            c.wrist_rotation[s], c.wrist_position[s], reference.tip_centres(model, poses)
        )
        target = reference.targets(c.widths[s], reference.radii(model))
        np.testing.assert_allclose(tips[:, [0, 2]], target[:, [0, 2]], atol=TIP_TOL)
        np.testing.assert_allclose(tips[[0, 2], 1], 0.0, atol=TIP_TOL)
