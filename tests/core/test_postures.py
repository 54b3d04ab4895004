"""Pregrasp, squeeze and approach (service/core/postures/compute.py) for every shipped hand at
sizes of its feasible region, checked through yourdfpy's reading of the URDF (tests/core/urdf_fk.py)
and the model's collision boxes and fingertip spheres, not through the project's kinematics."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import FINGER_ROLES
from service.core.postures.compute import (
    APPROACH,
    PostureBatch,
    Postures,
    grasp_postures,
    many_postures,
)
from service.core.search.optimal import optimal_configurations
from service.core.solve import ik, layout
from service.core.solve.configurations import Configurations
from tests.core import reference
from tests.core.hands import Hand
from tests.core.urdf_fk import UrdfBox

CANDIDATES = [
    (0.03, 0.05),
    (0.01, 0.04),
    (0.04, 0.06),
    (0.02, 0.07),
    (0.05, 0.035),
    (0.01, 0.08),
]
MIN_VALID = 3
REACH_TOL = 1e-9  # m: the clearance is reached to round-off
# m: the solver's precision: LEAP's rounded axes leave its tips up to 0.6 µm off their targets,
# so meeting the object by less is touching
CONTACT_TOL = 1e-6
PLACE_TOL = 1e-9  # m: the row's points against yourdfpy's


@dataclass(frozen=True)
class Case:
    """A hand's valid optima over CANDIDATES and their postures at the hand's defaults."""

    hand: Hand
    configs: Configurations
    postures: PostureBatch
    execution: Execution

    @property
    def model(self) -> HandModel:
        return self.hand.model

    def sizes(self) -> range:
        return range(self.configs.n)

    def wrist(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        return self.configs.wrist_rotation[k], self.configs.wrist_position[k]


@pytest.fixture(scope="module")
def case(shipped: Hand) -> Case:
    h = np.array([s[0] for s in CANDIDATES])
    w = np.array([s[1] for s in CANDIDATES])
    found = optimal_configurations(shipped.arrays, h, w).configurations
    valid = np.flatnonzero(found.valid)
    assert valid.size >= MIN_VALID, f"{shipped.name}: only {valid.size} valid sizes"
    configs = Configurations(found.heights[valid], found.widths[valid], found.rows[valid])
    execution = shipped.model.execution
    postures = many_postures(
        shipped.model, configs.rows, configs.heights, configs.widths, execution
    )
    return Case(shipped, configs, postures, execution)


# ------------------------------------------------------------------ the reference geometry
def _poses(hand: Hand, q: np.ndarray) -> dict[str, np.ndarray]:
    """yourdfpy's link poses in the model's root link's frame."""
    poses = hand.fk.poses(reference.joint_cfg(hand.model.actuated_joint_names, q.tolist()))
    to_root = np.linalg.inv(poses[hand.model.root_link])
    return {name: to_root @ pose for name, pose in poses.items()}


def _model_boxes(model: HandModel) -> list[UrdfBox]:
    """The model's collision boxes, as boxes on yourdfpy's links."""
    boxes = []
    for b in model.boxes:
        origin = np.eye(4)
        origin[:3, :3] = Rotation.from_euler("xyz", b.rpy).as_matrix()
        origin[:3, 3] = b.xyz
        boxes.append(UrdfBox(b.link, np.asarray(b.size, dtype=float), origin))
    return boxes


def _tips(case: Case, k: int, poses: dict[str, np.ndarray]) -> np.ndarray:
    """(4, 3) fingertip sphere centres in O."""
    rot, pos = case.wrist(k)
    return reference.to_object(rot, pos, reference.tip_centres(case.model, poses))


def _gaps(case: Case, k: int, tips: np.ndarray) -> np.ndarray:
    """(4,) each fingertip surface's distance from its face's plane (thumb x = -w/2)."""
    r = reference.radii(case.model)
    half = case.configs.widths[k] / 2
    return np.array([-half - tips[0, 0] - r[0], *(tips[1:, 0] - r[1:] - half)])


def _links_below(model: HandModel, link: str) -> set[str]:
    below = {link}
    grew = True
    while grew:
        grew = False
        for j in model.joints:
            if j.parent in below and j.child not in below:
                below.add(j.child)
                grew = True
    return below


def _turning_links(model: HandModel, role: str) -> set[str]:
    """The links a finger's flexion turns: below its first flexion joint."""
    first = model.actuated_joint_names[_flexion(model, role)[0]]
    return _links_below(model, model.joint(first).child)


def _meets_object(
    case: Case,
    k: int,
    poses: dict[str, np.ndarray],
    links: set[str] | None = None,
    height: float | None = None,
) -> bool:
    """Whether the boxes (of ``links``, default all) or the fingertip spheres (whose link is
    among ``links``) meet V = {|x| <= w/2, z <= h} (h: size k's, or ``height``), by linear
    programmes over the boxes."""
    rot, pos = case.wrist(k)
    h = case.configs.heights[k] if height is None else height
    half = case.configs.widths[k] / 2
    boxes = [b for b in _model_boxes(case.model) if links is None or b.link in links]
    if reference.lowest_box_point(boxes, poses, rot, pos, half - CONTACT_TOL) < h - CONTACT_TOL:
        return True
    tips = _tips(case, k, poses)
    for f, role in enumerate(FINGER_ROLES):
        if links is not None and case.model.tip(role).link not in links:
            continue
        gap = np.hypot(max(abs(tips[f, 0]) - half, 0.0), max(tips[f, 2] - h, 0.0))
        if gap < case.model.tip(role).radius - CONTACT_TOL:
            return True
    return False


def _lowest_point(case: Case, k: int, poses: dict[str, np.ndarray]) -> float:
    """The lowest z in O of the whole hand's collision geometry."""
    rot, pos = case.wrist(k)
    lowest = np.inf
    for box in _model_boxes(case.model):
        pose = poses[box.link] @ box.origin
        axes_z = (rot @ pose[:3, :3])[2] * box.size / 2
        lowest = min(lowest, (rot @ pose[:3, 3] + pos)[2] - np.abs(axes_z).sum())
    tips = _tips(case, k, poses)
    return float(min(lowest, (tips[:, 2] - reference.radii(case.model)).min()))


def _flexion(model: HandModel, role: str) -> list[int]:
    names = model.actuated_joint_names
    finger = model.finger(role)
    return [
        names.index(n) for n, fn in zip(finger.joints, finger.functions, strict=True)
        if fn == "flexion"
    ]  # fmt: skip


def _limits(model: HandModel) -> np.ndarray:
    names = model.actuated_joint_names
    return np.array([[model.joint(n).lower, model.joint(n).upper] for n in names])


def _opening_signs(case: Case, role: str) -> np.ndarray:
    """The way each flexion joint of ``role`` opens, from the URDF alone: the last one away
    from the middle of its range (a finger closes further than it opens; no shipped hand
    declares a pad), the others by their axes' sense relative to it."""
    joints = [case.model.actuated_joint_names[j] for j in _flexion(case.model, role)]
    assert case.model.tip(role).pad is None
    poses = _poses(case.hand, case.configs.joints[0])
    sense = reference.flexion_signs(case.hand.fk, poses, joints)
    lo, hi = case.hand.fk.limits(joints[-1])
    closing_last = 1.0 if lo + hi >= 0 else -1.0
    return np.asarray(-closing_last * sense * sense[-1])


def _opened(case: Case, k: int, role: str, delta: float) -> np.ndarray:
    """The grasp with ``role``'s flexion opened by ``delta``, each joint stopped at its limit."""
    q = case.configs.joints[k].copy()
    lim = _limits(case.model)
    for j, s in zip(_flexion(case.model, role), _opening_signs(case, role), strict=True):
        q[j] = np.clip(q[j] + s * delta, lim[j, 0], lim[j, 1]) if delta > 0 else q[j]
    return q


# ------------------------------------------------------------------------------ the tests
def test_single_answers_are_the_batch_rows(case: Case) -> None:
    for k in case.sizes():
        one = grasp_postures(
            case.model, case.configs.rows[k].tolist(), case.configs.heights[k],
            case.configs.widths[k], case.execution,
        )  # fmt: skip
        assert one == case.postures[k]
    assert len(case.postures) == case.configs.n


def test_the_grasp_is_the_rows_contact_posture(case: Case) -> None:
    for k in case.sizes():
        p = case.postures[k]
        assert p.grasp == case.configs.joints[k].tolist()
        tips = _tips(case, k, _poses(case.hand, np.array(p.grasp)))
        np.testing.assert_allclose(tips, case.configs.tip_centres[k], atol=PLACE_TOL)
        gaps = _gaps(case, k, tips)
        np.testing.assert_allclose(gaps, 0.0, atol=CONTACT_TOL)


def test_opening_moves_every_fingertip_away_from_its_face(case: Case) -> None:
    """Each finger's flexion opened by a growing angle (the rule's direction, from the URDF)
    takes its tip steadily further from its face, for every hand and size."""
    for k in case.sizes():
        gaps = []
        for delta in np.linspace(0.0, 0.3, 7):
            q = case.configs.joints[k].copy()
            for role in FINGER_ROLES:
                flex = _flexion(case.model, role)
                q[flex] = _opened(case, k, role, delta)[flex]
            gaps.append(_gaps(case, k, _tips(case, k, _poses(case.hand, q))))
        steps = np.diff(np.array(gaps), axis=0)
        assert (steps > 1e-4).all(), f"{case.hand.name} size {k}: tip gaps {np.array(gaps)}"
        np.testing.assert_allclose(gaps[0], 0.0, atol=CONTACT_TOL)  # touching in the grasp


def test_pregrasp_opens_only_the_flexion_by_one_angle(case: Case) -> None:
    lim = _limits(case.model)
    for k in case.sizes():
        p = case.postures[k]
        change = np.array(p.pregrasp) - np.array(p.grasp)
        moved = set()
        for role in FINGER_ROLES:
            flex = _flexion(case.model, role)
            moved |= set(flex)
            d = change[flex]
            signs = _opening_signs(case, role)
            assert (d * signs >= 0).all(), f"{role} closes: {d}"
            delta = np.abs(d).max()
            assert delta > 0
            at_limit = np.isclose(np.array(p.pregrasp)[flex], lim[flex, 0], atol=1e-12)
            at_limit |= np.isclose(np.array(p.pregrasp)[flex], lim[flex, 1], atol=1e-12)
            np.testing.assert_allclose(np.abs(d[~at_limit]), delta, rtol=0, atol=1e-12)
            assert (np.abs(d[at_limit]) <= delta + 1e-12).all()
        others = [j for j in range(change.size) if j not in moved]
        np.testing.assert_array_equal(change[others], 0.0)


def test_pregrasp_clears_the_faces_and_the_object(case: Case) -> None:
    c = case.execution.clearance
    for k in case.sizes():
        p = case.postures[k]
        poses = _poses(case.hand, np.array(p.pregrasp))
        gaps = _gaps(case, k, _tips(case, k, poses))
        assert (gaps >= c - REACH_TOL).all(), gaps
        assert p.clearance == pytest.approx(gaps.min(), abs=PLACE_TOL)
        assert p.clearance <= c + 1e-6  # the smallest opening: no more than asked
        assert not _meets_object(case, k, poses), "the pregrasp hand meets the object"
        assert not _meets_object(case, k, _poses(case.hand, np.array(p.grasp)))


def _assert_smallest_openings(case: Case, k: int, p: Postures, height: float) -> int:
    """Each finger opened 0.2 mrad less than in ``p`` is short of the clearance or its
    turning geometry meets V (of ``height``); returns how many fingers a collision bounds
    (their tip beyond the clearance)."""
    c = case.execution.clearance
    change = np.array(p.pregrasp) - np.array(p.grasp)
    gaps = _gaps(case, k, _tips(case, k, _poses(case.hand, np.array(p.pregrasp))))
    bound = 0
    for f, role in enumerate(FINGER_ROLES):
        delta = np.abs(change[_flexion(case.model, role)]).max()
        poses = _poses(case.hand, _opened(case, k, role, delta - 2e-4))
        short = _gaps(case, k, _tips(case, k, poses))[f] < c
        turning = _turning_links(case.model, role)
        assert short or _meets_object(case, k, poses, turning, height), f"{role} opens too far"
        bound += int(gaps[f] > c + 1e-4)
    return bound


def test_pregrasp_is_the_smallest_opening(case: Case) -> None:
    for k in case.sizes():
        _assert_smallest_openings(case, k, case.postures[k], case.configs.heights[k])


def test_openings_a_collision_bounds(case: Case) -> None:
    """Over objects taller than a grasp leaves room for, the links near a finger's knuckles
    meet the object where its tip would clear the face: the opening is then bounded by that
    collision (scan and bisection), and still the smallest clear one; where no opening clears
    the object, the finger opens fully and the clearance achieved is 0."""
    c = case.execution.clearance
    lim = _limits(case.model)
    bound = 0
    for k in case.sizes():
        row = case.configs.rows[k]
        for extra in (0.005, 0.01, 0.02, 0.04):
            h = float(row[layout.HALLOW]) + extra
            p = grasp_postures(case.model, row, h, case.configs.widths[k], case.execution)
            poses = _poses(case.hand, np.array(p.pregrasp))
            gaps = _gaps(case, k, _tips(case, k, poses))
            clear = [
                not _meets_object(case, k, poses, _turning_links(case.model, role), h)
                for role in FINGER_ROLES
            ]
            if p.clearance > 0:
                assert all(clear) and (gaps >= c - REACH_TOL).all()
                assert p.clearance == pytest.approx(gaps.min(), abs=PLACE_TOL)
                bound += _assert_smallest_openings(case, k, p, h)
            else:
                stuck = [role for role, ok in zip(FINGER_ROLES, clear, strict=True) if not ok]
                assert stuck
                for role in stuck:  # fully open
                    flex = _flexion(case.model, role)
                    end = np.where(_opening_signs(case, role) > 0, lim[flex, 1], lim[flex, 0])
                    np.testing.assert_allclose(np.array(p.pregrasp)[flex], end, atol=1e-12)
    assert bound > 0, "no opening was bounded by a collision"


def test_approach_distances_follow_their_definitions(case: Case) -> None:
    c = case.execution.clearance
    for k in case.sizes():
        p = case.postures[k]
        h = case.configs.heights[k]
        assert p.approach == list(APPROACH) == [0.0, 0.0, -1.0]
        lowest = _lowest_point(case, k, _poses(case.hand, np.array(p.pregrasp)))
        assert p.desired_distance == pytest.approx(max(0.0, h + c - lowest), abs=1e-12)
        assert p.min_distance == pytest.approx(max(0.0, h - lowest), abs=1e-12)
        assert 0.0 < p.min_distance < p.desired_distance
        pos = case.configs.wrist_position[k]
        back = np.array(p.pregrasp_wrist_position)
        np.testing.assert_allclose(back, pos - p.desired_distance * np.array(APPROACH))
        # from there the whole pregrasp hand is the clearance above the object's top
        assert lowest + (back - pos)[2] == pytest.approx(h + c, abs=1e-12)


@pytest.fixture(scope="module")
def jacobians(case: Case) -> list[np.ndarray]:
    """Per size, (4, 3, n) ∂contact/∂q in O by central differences of yourdfpy's FK."""
    return [_contact_jacobians(case, k) for k in case.sizes()]


def _contact_jacobians(case: Case, k: int) -> np.ndarray:
    """(4, 3, n) ∂contact/∂q in O by central differences of yourdfpy's FK, each contact point
    fixed to its tip link."""
    model = case.model
    q = case.configs.joints[k]
    rot, pos = case.wrist(k)
    poses = _poses(case.hand, q)
    fixed = []
    for f, role in enumerate(FINGER_ROLES):
        contact_root = rot.T @ (case.configs.contacts[k, f] - pos)
        fixed.append(np.linalg.solve(poses[model.tip(role).link], [*contact_root, 1.0]))
    eps = 1e-6
    jac = np.zeros((4, 3, q.size))
    for j in range(q.size):
        moved = []
        for step in (eps, -eps):
            dq = q.copy()
            dq[j] += step
            p = _poses(case.hand, dq)
            moved.append([p[model.tip(r).link] @ fixed[f] for f, r in enumerate(FINGER_ROLES)])
        diff = (np.array(moved[0]) - np.array(moved[1]))[:, :3] / (2 * eps)
        jac[:, :, j] = diff @ rot.T
    return jac


def _finger_joints(model: HandModel, role: str) -> list[int]:
    return [model.actuated_joint_names.index(n) for n in model.finger(role).joints]


def _forces(case: Case) -> np.ndarray:
    """(4, 3) what each fingertip pushes on the object with: F along the direction it
    presses for index, middle, ring (into the fingers' face, -x); the thumb the negative of
    their sum."""
    f = case.execution.force * reference.contact_normals()
    f[0] = -f[1:].sum(axis=0)
    return np.asarray(f)


def test_squeeze_is_the_jacobian_transpose_step(case: Case, jacobians: list[np.ndarray]) -> None:
    lim = _limits(case.model)
    k_stiff = case.execution.stiffness
    for k in case.sizes():
        p = case.postures[k]
        jac = jacobians[k]
        expected = np.array(p.grasp)
        for f, role in enumerate(FINGER_ROLES):
            joints = _finger_joints(case.model, role)
            expected[joints] += jac[f][:, joints].T @ _forces(case)[f] / k_stiff
        clipped = np.clip(expected, lim[:, 0], lim[:, 1])
        np.testing.assert_allclose(p.squeeze, clipped, atol=1e-7)
        assert p.squeeze_clamped == bool((clipped != expected).any())


def test_squeeze_forces_balance(case: Case, jacobians: list[np.ndarray]) -> None:
    """The forces the squeeze's posture errors press with (recovered through the URDF's
    Jacobians): F into each finger's face, the thumb opposing their sum, none net."""
    k_stiff = case.execution.stiffness
    checked = 0
    for k in case.sizes():
        p = case.postures[k]
        jac = jacobians[k]
        dq = np.array(p.squeeze) - np.array(p.grasp)
        forces = np.zeros((4, 3))
        for f, role in enumerate(FINGER_ROLES):
            joints = _finger_joints(case.model, role)
            forces[f] = np.linalg.lstsq(jac[f][:, joints].T, k_stiff * dq[joints], rcond=None)[0]
        if p.squeeze_clamped:
            continue
        np.testing.assert_allclose(forces, _forces(case), atol=1e-5 * case.execution.force)
        np.testing.assert_allclose(forces.sum(axis=0), 0.0, atol=1e-5 * case.execution.force)
        np.testing.assert_allclose(forces[1:, 0], -case.execution.force, rtol=1e-5)
        checked += 1
    assert checked >= 1


def test_every_posture_is_within_the_joint_limits(case: Case) -> None:
    lim = _limits(case.model)
    for k in case.sizes():
        p = case.postures[k]
        for q in (p.pregrasp, p.grasp, p.squeeze):
            assert (np.array(q) >= lim[:, 0] - ik.LIMIT_TOL).all()
            assert (np.array(q) <= lim[:, 1] + ik.LIMIT_TOL).all()
        assert (np.array(p.squeeze) >= lim[:, 0]).all() and (np.array(p.squeeze) <= lim[:, 1]).all()


def test_the_limits_stop_a_wide_opening_and_a_hard_squeeze(case: Case) -> None:
    lim = _limits(case.model)
    wide = Execution(clearance=0.5, force=500.0, stiffness=case.execution.stiffness)
    p = grasp_postures(
        case.model, case.configs.rows[0], case.configs.heights[0], case.configs.widths[0], wide
    )
    assert p.clearance < 0.5
    for role in FINGER_ROLES:  # every flexion joint at its opening limit
        flex = _flexion(case.model, role)
        end = np.where(_opening_signs(case, role) > 0, lim[flex, 1], lim[flex, 0])
        np.testing.assert_allclose(np.array(p.pregrasp)[flex], end, atol=1e-12)
    assert p.squeeze_clamped
    squeeze = np.array(p.squeeze)
    assert ((squeeze == lim[:, 0]) | (squeeze == lim[:, 1])).any()


def test_no_clearance_and_no_force_keep_the_grasp(case: Case) -> None:
    still = Execution(clearance=0.0, force=0.0, stiffness=1.0)
    batch = many_postures(case.model, case.configs.rows, case.configs.heights,
                          case.configs.widths, still)  # fmt: skip
    np.testing.assert_array_equal(batch.pregrasp, case.configs.joints)
    np.testing.assert_array_equal(batch.squeeze, case.configs.joints)
    np.testing.assert_allclose(batch.desired_distance, batch.min_distance)
    np.testing.assert_allclose(batch.clearance, 0.0, atol=CONTACT_TOL)
    assert not batch.squeeze_clamped.any()


def test_executions_per_row_and_unsolved_rows(case: Case) -> None:
    rows = case.configs.rows[:2].copy()
    h, w = case.configs.heights[:2], case.configs.widths[:2]
    other = replace(case.execution, clearance=0.02, force=2.0)
    batch = many_postures(case.model, rows, h, w, [case.execution, other])
    assert batch[0] == case.postures[0]
    assert batch[1] == grasp_postures(case.model, rows[1], h[1], w[1], other)
    rows[1, layout.STATUS] = ik.THUMB_UNREACHABLE
    batch = many_postures(case.model, rows, h, w, case.execution)
    assert batch[0] == case.postures[0]
    assert np.isnan(batch.rows[1]).all()
    with pytest.raises(ValueError, match="no solved configuration"):
        grasp_postures(case.model, rows[1], h[1], w[1], case.execution)
    with pytest.raises(ValueError, match="2 answers"):
        many_postures(case.model, rows, h, w, [case.execution])
    with pytest.raises(ValueError, match="stiffness > 0"):
        grasp_postures(case.model, rows[0], h[0], w[0], replace(case.execution, stiffness=0.0))
