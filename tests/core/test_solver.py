from __future__ import annotations

import numpy as np
import pytest

from service.core import ik
from service.core.hand_model import HandModel
from service.core.quality import QualityParams, height_quality, joint_quality, tip_quality
from service.core.search import SearchParams, initial_references, optimal_configurations
from service.core.solver import solve_configurations
from service.core.structure import arrays_for
from tests.core import reference

SIZES = [(0.03, 0.05), (0.01, 0.04), (0.06, 0.035), (0.015, 0.07), (0.04, 0.06)]


@pytest.fixture(scope="module")
def optimal():
    h = np.array([s[0] for s in SIZES])
    w = np.array([s[1] for s in SIZES])
    return optimal_configurations("allegro_right", h, w)


def _targets(width: float, r: float) -> np.ndarray:
    return np.array(
        [
            [-width / 2 - r, 0, 0],
            [width / 2 + r, 0, 0],
            [width / 2 + r, 0, 0],
            [width / 2 + r, 0, 0],
        ]
    )


def test_fk_round_trip_puts_fingertips_on_targets(model: HandModel, optimal) -> None:
    c = optimal.configurations
    assert c.valid.all(), "these sizes are inside the Allegro's feasible domain"
    rng = np.random.default_rng(3)
    # optimal configurations plus random reference points near them
    refs = np.concatenate([c.reference_points, c.reference_points + rng.normal(0, 0.004, (5, 3))])
    h = np.concatenate([c.heights, c.heights])
    w = np.concatenate([c.widths, c.widths])
    solved = solve_configurations(model, h, w, refs)
    checked = 0
    for s in np.flatnonzero(solved.status == ik.OK):
        tips = reference.tip_centres_in_object(
            model, solved.joints[s], solved.wrist_rotation[s], solved.wrist_position[s]
        )
        target = _targets(w[s], model.tip_radius)
        np.testing.assert_allclose(tips[:, [0, 2]], target[:, [0, 2]], atol=1e-6)
        np.testing.assert_allclose(tips[[0, 2], 1], 0.0, atol=1e-6)  # thumb and middle at y=0
        np.testing.assert_allclose(tips, solved.tip_centres[s], atol=1e-9)
        # P_T-C is where the reference joint sits
        ref_joint = reference.link_poses(model, solved.joints[s])["link_12.0"][:3, 3]
        np.testing.assert_allclose(
            solved.wrist_rotation[s] @ ref_joint + solved.wrist_position[s], refs[s], atol=1e-9
        )
        checked += 1
    assert checked >= 5


def test_rules_the_solver_applies(optimal) -> None:
    c = optimal.configurations
    q = c.joints
    np.testing.assert_allclose(q[:, [0, 4, 8]], 0.0)  # spreads at 0
    np.testing.assert_allclose(q[:, 5], q[:, 6])  # middle: equal flexion
    np.testing.assert_allclose(q[:, 6], q[:, 7])
    np.testing.assert_allclose(q[:, 14], q[:, 15])  # thumb flexions equal
    np.testing.assert_allclose(q[:, [2, 10]], q[:, [3, 11]])  # index/ring distal pair equal
    np.testing.assert_allclose(c.wrist_angles[:, 2], 0.0)  # Θ_H-6 fixed
    rot = c.wrist_rotation
    np.testing.assert_allclose(
        np.einsum("nij,nkj->nik", rot, rot), np.tile(np.eye(3), (5, 1, 1)), atol=1e-12
    )


def test_quality_is_the_product_of_its_factors(model: HandModel, optimal) -> None:
    c = optimal.configurations
    arrays = arrays_for("allegro_right")
    p = QualityParams()
    (lo11, hi11), (lo12, hi12) = model.tip_ranges
    for s in range(c.n):
        q_hand = np.prod(
            [joint_quality(c.joints[s, j], *arrays.limits[j], p.joint_decay) for j in range(16)]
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


def test_allowed_height_is_the_exact_lowest_point_of_the_boxes_over_the_object(
    model: HandModel, optimal
) -> None:
    from scipy.optimize import linprog
    from scipy.spatial.transform import Rotation

    c = optimal.configurations
    for s in range(c.n):
        poses = reference.link_poses(model, c.joints[s])
        half = c.widths[s] / 2
        lowest = np.inf
        for b in model.boxes:
            link = poses[b.link]
            rot = c.wrist_rotation[s] @ link[:3, :3] @ Rotation.from_euler("xyz", b.rpy).as_matrix()
            centre = c.wrist_rotation[s] @ (link[:3, :3] @ b.xyz + link[:3, 3])
            centre = centre + c.wrist_position[s]
            axes = rot * (np.asarray(b.size) / 2)  # columns: half edges in O
            # lowest z of the box inside the column |x| <= w/2: a linear programme in the
            # box's own coordinates u in [-1, 1]^3
            res = linprog(
                axes[2],
                A_ub=np.array([axes[0], -axes[0]]),
                b_ub=np.array([half - centre[0], half + centre[0]]),
                bounds=[(-1, 1)] * 3,
            )
            if res.status == 0:
                lowest = min(lowest, centre[2] + res.fun)
        expected = min(max(lowest, 0.0), 1.0)  # none over the object: reported as 1 m
        assert c.allowed_height[s] == pytest.approx(expected, abs=1e-9)


def test_unreachable_targets_score_zero(model: HandModel) -> None:
    far = solve_configurations(model, [0.03, 0.03], [0.05, -1.0], [[0.0, 0.0, 1.0], [0, 0, 0.1]])
    assert far.status[0] == ik.MIDDLE_UNREACHABLE
    assert far.status[1] == ik.BAD_INPUT
    np.testing.assert_array_equal(far.q, 0.0)
    assert not far.valid.any()


def test_batch_equals_one_at_a_time(optimal) -> None:
    c = optimal.configurations
    for s in range(c.n):
        one = optimal_configurations("allegro_right", [c.heights[s]], [c.widths[s]])
        np.testing.assert_array_equal(one.configurations.rows[0], c.rows[s])
    rng = np.random.default_rng(4)
    refs = c.reference_points + rng.normal(0, 0.003, c.reference_points.shape)
    batch = solve_configurations("allegro_right", c.heights, c.widths, refs)
    for s in range(c.n):
        one = solve_configurations("allegro_right", [c.heights[s]], [c.widths[s]], refs[s])
        np.testing.assert_array_equal(one.rows[0], batch.rows[s])


def test_greedy_search_ends_where_no_neighbour_is_better(optimal) -> None:
    c = optimal.configurations
    search = SearchParams()
    for s in range(c.n):
        step = optimal.final_step[s]
        assert step == pytest.approx(search.last_step)
        best = c.reference_points[s]
        neighbours = np.array([best + sign * step * e for e in np.eye(3) for sign in (-1, 1)])
        around = solve_configurations(
            "allegro_right", np.full(6, c.heights[s]), np.full(6, c.widths[s]), neighbours
        )
        assert (around.q <= c.q[s]).all()
        assert optimal.evaluations[s] > 6


def test_step_i_lies_between_the_contacts_above_the_grasp_plane() -> None:
    refs = initial_references("allegro_right", [0.02, 0.05, 0.08])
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


def test_cli_solve_prints_the_answer_and_refuses_ungraspable_sizes() -> None:
    import json
    import subprocess
    import sys

    ok = subprocess.run(
        [sys.executable, "-m", "offline", "solve", "--height", "0.03", "--width", "0.05", "--json"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert ok.returncode == 0, ok.stderr
    answer = json.loads(ok.stdout)
    assert answer["valid"] and answer["method"] == "optimal"
    assert answer["joints"]["name"][0] == "joint_0.0" and len(answer["joints"]["position"]) == 16
    bad = subprocess.run(
        [sys.executable, "-m", "offline", "solve", "--height", "0.1", "--width", "0.08"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert bad.returncode == 3
    assert "ungraspable" in bad.stderr
