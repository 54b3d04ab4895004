"""The MuJoCo check of grasps (offline/mjcf.py, offline/physics.py), end to end on the
service's own answers and postures.

Independent references: the converted model's link poses against the service's kinematics
and yourdfpy's reading of the URDF; the service's squeeze against one computed here from
MuJoCo's own Jacobian (``mj_jac``) with the same definition.
"""

from __future__ import annotations

import dataclasses
import io
from functools import cache
from typing import Any

import mujoco
import numpy as np
import pytest

from offline.mjcf import SceneSpec, grasp_mjcf, grasp_spec, hand_spec
from offline.physics import (
    DIRECTIONS,
    GraspInputs,
    PhysicsParams,
    RenderUnavailable,
    check_grasp,
    check_grasps,
    render_grasp,
)
from service.api.wire import to_wire
from service.core.grasp import Refusal, optimal_grasp
from service.core.hand.model import HandModel, link_names, load_hand
from service.core.hand.roles import FINGER_ROLES
from service.core.kinematics.tree import forward_kinematics
from service.core.solve.quality import QualityParams
from tests.core.hands import ALL_HANDS, SHIPPED, hand_under_test

PARAMS = PhysicsParams()
SIZE = (0.03, 0.05)  # height, width: graspable by every shipped hand


@cache
def answer(hand: str, height: float, width: float) -> dict[str, Any]:
    """The service's optimal answer in O, with its postures."""
    found = optimal_grasp(load_hand(hand), None, height, width, QualityParams())
    assert not isinstance(found, Refusal), found
    assert found.valid
    return dict(to_wire(found))


def inputs(hand: str, height: float = SIZE[0], width: float = SIZE[1]) -> GraspInputs:
    return GraspInputs.from_answer(answer(hand, height, width))


def compiled_hand(model: HandModel, q: dict[str, float]) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The converted hand at the identity wrist pose, at joint angles ``q``."""
    scene = SceneSpec((0, 0, 0), (0, 0, 0, 1), (0, 0, 0), (0, 0, 0), 0.1, 1.0, 1.0)
    m = hand_spec(model, scene).compile()
    d = mujoco.MjData(m)
    for name, value in q.items():
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = value
    mujoco.mj_kinematics(m, d)
    return m, d


def random_posture(model: HandModel, seed: int) -> dict[str, float]:
    rng = np.random.default_rng(seed)
    return {
        j.name: float(rng.uniform(j.lower, j.upper)) for j in model.joints if j.type == "revolute"
    }


@pytest.mark.parametrize("name", ALL_HANDS)
def test_link_poses_match_service_and_yourdfpy(name: str) -> None:
    """Every link's pose and every fingertip sphere centre of the converted model at a random
    posture: as the service's kernels and as yourdfpy compute them from the URDF."""
    hand = hand_under_test(name)
    model = hand.model
    q = random_posture(model, seed=3)
    m, d = compiled_hand(model, q)
    names = model.actuated_joint_names
    rot, pos = forward_kinematics(model, [q[n] for n in names])
    urdf = hand.fk.poses(q)
    root = np.linalg.inv(urdf[model.root_link])
    for k, link in enumerate(link_names(model)):
        body = m.body(link).id
        np.testing.assert_allclose(d.xpos[body], pos[k], atol=1e-12)
        np.testing.assert_allclose(d.xmat[body].reshape(3, 3), rot[k], atol=1e-12)
        pose = root @ urdf[link]
        np.testing.assert_allclose(d.xpos[body], pose[:3, 3], atol=1e-9)
        np.testing.assert_allclose(d.xmat[body].reshape(3, 3), pose[:3, :3], atol=1e-9)
    for role in FINGER_ROLES:
        tip = model.tip(role)
        geom = m.geom(f"{role}/tip").id
        expected = root @ urdf[tip.link] @ np.array([*tip.centre, 1.0])
        np.testing.assert_allclose(d.geom_xpos[geom], expected[:3], atol=1e-9)
        assert m.geom_size[geom][0] == tip.radius
    assert m.nu == len(names) and m.ngeom == len(model.boxes) + 4


@pytest.mark.parametrize("hand", SHIPPED)
def test_scene_places_the_answer(hand: str) -> None:
    """At the answer's wrist pose and grasp posture the fingertip spheres sit on the answer's
    centres, touching the box (to MuJoCo's distance tolerance); the MJCF text (printed to ~7
    digits) loads to the same scene."""
    g = inputs(hand)
    a = answer(hand, *SIZE)
    model = load_hand(hand)
    compiled = grasp_spec(model, g.scene(PARAMS)).compile()
    from_text = mujoco.MjModel.from_xml_string(grasp_mjcf(model, g.scene(PARAMS)))
    for m, tol in ((compiled, 1e-12), (from_text, 1e-6)):
        d = mujoco.MjData(m)
        for name, value in zip(g.joint_names, g.grasp, strict=True):
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = value
        mujoco.mj_forward(m, d)
        box = m.geom("object").id
        for role in FINGER_ROLES:
            geom = m.geom(f"{role}/tip").id
            centre = a["contacts"][role]["fingertip_centre"]
            np.testing.assert_allclose(d.geom_xpos[geom], centre, atol=tol)
            assert abs(mujoco.mj_geomDistance(m, d, geom, box, 0.05, None)) < max(tol, 1e-6)
    lo, hi = g.scene(PARAMS).box_lo, g.scene(PARAMS).box_hi
    assert (lo[0], hi[0], lo[2], hi[2]) == pytest.approx((-0.025, 0.025, -0.03, 0.03))
    ys = [c[1] for c in g.contacts]
    assert lo[1] == pytest.approx(min(ys) - PARAMS.y_margin)
    assert hi[1] == pytest.approx(max(ys) + PARAMS.y_margin)


def mujoco_squeeze(model: HandModel, g: GraspInputs, force: float, stiffness: float) -> np.ndarray:
    """The squeeze by its definition, from MuJoCo's Jacobian: grasp + Jᵀf/k per grasping
    finger, J of the contact point on the tip link, f = F·(−1, 0, 0) for index, middle and
    ring, the thumb −(their sum); clamped to the joint limits."""
    scene = dataclasses.replace(g.scene(PARAMS), stiffness=stiffness)
    m = hand_spec(model, scene).compile()
    d = mujoco.MjData(m)
    names = list(g.joint_names)
    for name, value in zip(names, g.grasp, strict=True):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = value
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    out = np.array(g.grasp)
    push = force * np.array([-1.0, 0.0, 0.0])
    for role, contact in zip(FINGER_ROLES, g.contacts, strict=True):
        finger = model.finger(role)
        f = -3.0 * push if role == "thumb" else push
        jac = np.zeros((3, m.nv))
        mujoco.mj_jac(m, d, jac, None, np.array(contact), m.body(model.tip(role).link).id)
        torque = jac.T @ f
        for name in finger.joints:
            out[names.index(name)] += torque[m.jnt_dofadr[m.joint(name).id]] / stiffness
    limits = np.array([(model.joint(n).lower, model.joint(n).upper) for n in names])
    return np.clip(out, limits[:, 0], limits[:, 1])


@pytest.mark.parametrize("hand", SHIPPED)
def test_service_squeeze_is_the_jacobian_squeeze(hand: str) -> None:
    model = load_hand(hand)
    g = inputs(hand)
    execution = answer(hand, *SIZE)["execution"]
    expected = mujoco_squeeze(model, g, execution["force"], execution["stiffness"])
    np.testing.assert_allclose(g.squeeze, expected, atol=1e-9)
    assert np.abs(np.array(g.squeeze) - np.array(g.grasp)).max() > 0.01  # it does squeeze


@pytest.mark.parametrize("hand", SHIPPED)
def test_answer_holds_in_every_direction(hand: str) -> None:
    model = load_hand(hand)
    result = check_grasp(model, inputs(hand), PARAMS)
    assert result.ok and result.held and result.static_ok, result.reason
    assert result.reason is None
    assert set(result.directions) == set(DIRECTIONS)
    for d in result.directions.values():
        assert d.displacement < 0.01 and d.rotation_deg < 10
    assert result.tips_in_contact == FINGER_ROLES
    assert result.tip_gap < 1e-6
    row = result.store_row()
    assert row["held"] and row["directions"]["+x"]["held"]


def test_without_squeeze_it_drops() -> None:
    g = inputs("allegro_right")
    result = check_grasp(load_hand("allegro_right"), dataclasses.replace(g, squeeze=g.grasp))
    assert not result.held and result.static_ok
    assert result.reason is not None and "not touching after the squeeze" in result.reason
    assert "slipped along -z" in result.reason


def test_low_friction_slips() -> None:
    result = check_grasp(load_hand("allegro_right"), inputs("allegro_right"), PhysicsParams(0.1))
    assert not result.held
    assert not result.directions["-z"].held and result.directions["+x"].held
    assert result.reason is not None and "slipped along -z" in result.reason


def test_each_direction_starts_from_the_squeezed_state_whatever_ran_before() -> None:
    """A heavy box fails some directions; each direction's result is the same run after any
    other (the state after the squeeze is restored, poses included), here in reverse order."""
    from offline.physics import DIRECTIONS, _direction, _Scene, _settle_squeeze

    model = load_hand("allegro_right")
    scene = _Scene(model, inputs("allegro_right"), dataclasses.replace(PARAMS, mass=0.5))
    _settle_squeeze(scene)
    state = np.empty(mujoco.mj_stateSize(scene.m, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(scene.m, scene.d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    forward = {k: _direction(scene, state, g) for k, g in DIRECTIONS.items()}
    backward = {k: _direction(scene, state, g) for k, g in reversed(DIRECTIONS.items())}
    assert forward == backward
    assert any(not r.held for r in forward.values()) and any(r.held for r in forward.values())


def test_a_diverging_simulation_is_not_held() -> None:
    """MuJoCo resets a diverging simulation to its start, where the box sits in the hand: a
    step far too long for the servos must fail, not pass as held."""
    result = check_grasp(
        load_hand("allegro_right"),
        dataclasses.replace(inputs("allegro_right"), stiffness=200.0),
        dataclasses.replace(PARAMS, timestep=0.05),
    )
    assert not result.held and all(r.unstable for r in result.directions.values())
    assert result.reason is not None and "diverged" in result.reason


def test_a_tall_box_ending_at_the_grasp_plane_tips_over() -> None:
    """With the box ending at z = 0 the contacts sit on its bottom edges: a tall narrow box
    turns out of the grasp, the same box continuing below it holds."""
    model = load_hand("allegro_right")
    g = inputs("allegro_right", 0.06, 0.025)
    assert check_grasp(model, g, PARAMS).held
    result = check_grasp(model, g, dataclasses.replace(PARAMS, below=0.0))
    assert not result.held
    assert result.reason is not None and "turned" in result.reason


def test_static_check_finds_penetrations() -> None:
    """The wrist 3 mm lower than the free height allows puts the hand into the box (less deep
    where the lowest link is beyond the box's y extent); the index finger spread onto the
    middle finger interpenetrates them."""
    model = load_hand("allegro_right")
    g = inputs("allegro_right")
    a = answer("allegro_right", *SIZE)
    drop = a["allowed_height"] - a["height"] + 0.003
    x, y, z = g.wrist_pos
    low = check_grasp(model, dataclasses.replace(g, wrist_pos=(x, y, z - drop)))
    assert not low.static_ok
    assert low.penetrations[0].geom2 == "object"
    assert PARAMS.penetration_limit < low.penetration < 0.003 + 1e-6
    assert low.reason is not None and low.reason.startswith("penetration: ")
    q = list(g.grasp)
    q[g.joint_names.index("joint_0.0")] = -0.47  # index abduction, towards the middle finger
    spread = check_grasp(model, dataclasses.replace(g, grasp=tuple(q), squeeze=tuple(q)))
    assert not spread.static_ok
    pair = {spread.penetrations[0].geom1.split("/")[0], spread.penetrations[0].geom2.split("/")[0]}
    assert pair & {"index", "link_3.0", "link_2.0"} and pair & {"link_7.0", "link_6.0", "middle"}


def test_deterministic_and_the_same_on_a_pool() -> None:
    model = load_hand("leap_right")
    grasps = [inputs("leap_right"), inputs("leap_right", 0.02, 0.08)]
    serial = check_grasps(model, grasps, PARAMS)
    again = check_grasp(model, grasps[0], PARAMS)
    assert again == serial[0]
    pooled = check_grasps(model, grasps, PARAMS, workers=2)
    assert pooled == serial
    assert PhysicsParams.from_dict(PARAMS.as_dict()) == PARAMS


def test_render_grasp_png() -> None:
    """The PNG decodes to the size asked, and shows the scene offline/mjcf.py colours: the
    light sky behind, the hand's grey links (HAND_RGBA), the box's cyan (OBJECT_RGBA) and the
    red thumb tip (TIP_RGBA; the other tips are behind the box from the default view)."""
    Image = pytest.importorskip("PIL.Image", reason="Pillow decodes the PNG")
    try:
        png = render_grasp(
            load_hand("allegro_right"), inputs("allegro_right"), width=160, height=120
        )
    except RenderUnavailable as e:
        pytest.skip(f"no headless OpenGL: {e}")
    assert png.startswith(b"\x89PNG")
    image = Image.open(io.BytesIO(png))
    assert image.format == "PNG" and image.size == (160, 120)
    rgb = np.asarray(image.convert("RGB"), dtype=np.int16)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    spread = rgb.max(axis=-1) - rgb.min(axis=-1)
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) > 100  # shaded, not a flat picture
    corners = rgb[[0, 0, -1, -1], [0, -1, 0, -1]]
    assert (corners.min(axis=-1) > 180).all() and (np.ptp(corners, axis=-1) < 30).all(), corners
    hand = (rgb.max(axis=-1) < 170) & (spread < 30)  # grey, darker than the sky
    box = np.minimum(g, b) - r > 60  # cyan
    thumb = r - np.maximum(g, b) > 80  # red
    assert hand.mean() > 0.03, f"the hand covers {hand.mean():.1%} of the picture"
    assert box.mean() > 0.02, f"the box covers {box.mean():.1%} of the picture"
    assert thumb.sum() >= 5, f"{thumb.sum()} red pixels of the thumb tip"
