"""A box on a table grasped and lifted in MuJoCo: whether a ``POST /grasp/box`` answer holds.

The build's check (:mod:`offline.physics`) holds a slab in six gravity directions with the
wrist fixed; this one plays the grasp as a robot would: the box stands on the support plane
under gravity, the hand is placed at the answer's wrist pose in its grasp posture, squeezes
(the grasp → squeeze targets, ramped), then rises ``lift`` metres along the plane's normal and
holds there. Held: the box's pose in the hand's frame moved at most ``displacement_limit``
and turned at most ``rotation_limit_deg`` from the squeezed grasp to the end of the hold
(so it rose with the hand). The scene is the build's (:mod:`offline.mjcf`: the same link
boxes, fingertip spheres, joints and servos); the hand's root gets one stiff slide joint
along the normal for the lift, and the table is a plane that touches the box only (as the
service keeps the hand clear of the support, a hand–table contact is not simulated but
reported: ``hand_clearance`` is the lowest hand geom's height above the plane before the lift).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from offline.mjcf import OBJECT_BODY, OBJECT_RGBA, SceneSpec, hand_spec
from offline.mjcf import _wxyz as _wxyz_of_xyzw
from offline.physics import PhysicsParams, _smoothstep
from service.core.hand.model import HandModel

LIFT_JOINT = "lift"
GRAVITY = 9.81


_BUILD = PhysicsParams()  # the build's check: the same box, contacts, squeeze and verdict


@dataclass(frozen=True)
class LiftParams:
    mass: float = _BUILD.mass  # kg
    friction: float = _BUILD.friction
    lift: float = 0.10  # m along the support's normal
    lift_seconds: float = 1.0
    hold_seconds: float = 1.0
    settle_seconds: float = 0.2  # the box comes to rest on the table, the hand at its grasp
    ramp_seconds: float = _BUILD.ramp  # grasp → squeeze targets
    squeeze_seconds: float = _BUILD.settle  # held at the squeeze before the lift
    displacement_limit: float = _BUILD.displacement_limit  # m
    rotation_limit_deg: float = _BUILD.rotation_limit_deg
    timestep: float = _BUILD.timestep
    impratio: float = _BUILD.impratio
    lift_stiffness: float = 20000.0  # N/m of the root's slide servo (a stiff arm)
    lift_damping: float = 400.0  # N·s/m


@dataclass(frozen=True)
class LiftResult:
    held: bool
    displacement: float  # m, the box in the hand's frame, squeezed → end of the hold
    rotation_deg: float
    risen: float  # m, how far the box's centre rose from where it stood
    hand_clearance: float  # m, the lowest hand geom above the support before the lift
    reason: str  # "" when held
    seconds: float


def _wxyz(rot: np.ndarray) -> list[float]:
    return _wxyz_of_xyzw(Rotation.from_matrix(rot).as_quat())


def _pose(d: mujoco.MjData, body: int) -> tuple[np.ndarray, np.ndarray]:
    return d.xpos[body].copy(), d.xmat[body].reshape(3, 3).copy()


def lift_check(
    model: HandModel,
    answer: Mapping[str, Any],
    size: np.ndarray,
    rot: np.ndarray,
    centre: np.ndarray,
    normal: np.ndarray,
    offset: float,
    params: LiftParams | None = None,
) -> LiftResult:
    """Grasp, squeeze and lift the box (edge lengths ``size`` along the columns of ``rot``,
    centred at ``centre``, in the world frame) standing on the plane ``normal · p = offset``
    with the world-frame ``answer`` (a box candidate's answer as JSON)."""
    start = time.perf_counter()
    p = params or LiftParams()
    if answer["wrist"]["frame"] != "world":
        raise ValueError("the lift check needs an answer in the world frame")
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    wrist_pos = np.asarray(answer["wrist"]["position"], dtype=float)
    wrist_rot = Rotation.from_quat(answer["wrist"]["orientation"]).as_matrix()
    names = list(answer["joints"]["name"])
    grasp = np.asarray(answer["postures"]["grasp"]["position"], dtype=float)
    squeeze = np.asarray(answer["postures"]["squeeze"]["position"], dtype=float)
    scene = SceneSpec(
        wrist_pos=tuple(float(v) for v in wrist_pos),  # type: ignore[arg-type]
        wrist_quat=tuple(float(v) for v in answer["wrist"]["orientation"]),  # type: ignore[arg-type]
        box_lo=(0.0, 0.0, 0.0), box_hi=(0.0, 0.0, 0.0), box_mass=p.mass, friction=p.friction,
        stiffness=float(answer["execution"]["stiffness"]), timestep=p.timestep,
        impratio=p.impratio,
    )  # fmt: skip
    spec = hand_spec(model, scene)
    spec.option.gravity = (-GRAVITY * n).tolist()
    root = spec.body(model.root_link)
    root.add_joint(
        name=LIFT_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=(wrist_rot.T @ n).tolist(),
        damping=p.lift_damping,
    )  # fmt: skip
    servo = spec.add_actuator(name=LIFT_JOINT, target=LIFT_JOINT, trntype=mujoco.mjtTrn.mjTRN_JOINT)
    servo.set_to_position(kp=p.lift_stiffness)
    plane_rot = Rotation.align_vectors([n], [[0.0, 0.0, 1.0]])[0].as_matrix()
    spec.worldbody.add_geom(
        name="support", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[1.0, 1.0, 0.01],
        pos=(offset * n).tolist(), quat=_wxyz(plane_rot), contype=1, conaffinity=0,
        friction=[p.friction, 0.0, 0.0], rgba=[0.8, 0.8, 0.75, 1.0],
    )  # fmt: skip
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=list(centre), quat=_wxyz(rot))
    body.add_freejoint(name=OBJECT_BODY)
    body.add_geom(
        name=OBJECT_BODY, type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.5 * np.asarray(size)).tolist(),
        mass=p.mass, contype=1, conaffinity=1, condim=3, friction=[p.friction, 0.0, 0.0],
        rgba=list(OBJECT_RGBA),
    )  # fmt: skip
    m = spec.compile()
    d = mujoco.MjData(m)
    act = [m.actuator(name).id for name in names]
    lift_act = m.actuator(LIFT_JOINT).id
    for name, q in zip(names, grasp, strict=True):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = q
    d.ctrl[act] = grasp
    mujoco.mj_forward(m, d)
    box, hand = m.body(OBJECT_BODY).id, m.body(model.root_link).id
    clearance = _hand_clearance(m, d, n, offset, box)
    pos_start = d.xpos[box].copy()

    def run(seconds: float, targets: Any = None) -> None:
        steps = round(seconds / m.opt.timestep)
        every = max(1, round(0.005 / m.opt.timestep))
        t0 = d.time
        for _ in range(0, steps, every):
            if targets is not None:
                targets((d.time - t0) / seconds)
            mujoco.mj_step(m, d, every)

    def ramp_squeeze(s: float) -> None:
        d.ctrl[act] = grasp + _smoothstep(s) * (squeeze - grasp)

    def rise(s: float) -> None:
        d.ctrl[lift_act] = p.lift * _smoothstep(s)

    run(p.settle_seconds)
    run(p.ramp_seconds, ramp_squeeze)
    d.ctrl[act] = squeeze
    run(p.squeeze_seconds)
    relative = _relative(d, hand, box)
    run(p.lift_seconds, rise)
    d.ctrl[lift_act] = p.lift
    run(p.hold_seconds)
    after = _relative(d, hand, box)
    shift = float(np.linalg.norm(after[0] - relative[0]))
    turn = float(np.degrees(Rotation.from_matrix(relative[1].T @ after[1]).magnitude()))
    risen = float(n @ (d.xpos[box] - pos_start))
    reasons = []
    if shift > p.displacement_limit:
        reasons.append(f"moved {1000 * shift:.0f} mm in the hand")
    if turn > p.rotation_limit_deg:
        reasons.append(f"turned {turn:.0f}° in the hand")
    return LiftResult(
        held=not reasons, displacement=shift, rotation_deg=turn, risen=risen,
        hand_clearance=clearance, reason="; ".join(reasons),
        seconds=time.perf_counter() - start,
    )  # fmt: skip


def _relative(d: mujoco.MjData, hand: int, box: int) -> tuple[np.ndarray, np.ndarray]:
    """The box's pose in the hand root's frame."""
    hp, hr = _pose(d, hand)
    bp, br = _pose(d, box)
    return hr.T @ (bp - hp), hr.T @ br


def _hand_clearance(
    m: mujoco.MjModel, d: mujoco.MjData, n: np.ndarray, offset: float, box: int
) -> float:
    """The lowest point of any hand geom above the plane (boxes by their corners, spheres by
    their radius)."""
    lowest = np.inf
    for g in range(m.ngeom):
        body = m.geom_bodyid[g]
        if body in (0, box):
            continue
        centre, rot, half = d.geom_xpos[g], d.geom_xmat[g].reshape(3, 3), m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
            low = n @ centre - half[0]
        else:
            low = n @ centre - np.abs(rot.T @ n) @ half
        lowest = min(lowest, float(low))
    return lowest - offset


__all__ = ["LiftParams", "LiftResult", "lift_check"]
