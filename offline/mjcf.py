"""A hand model as a MuJoCo scene: the hand fixed at a wrist pose and a free box to grasp.

The scene is what the service believes the hand is, nothing more: the kinematic tree of the
model's joints (URDF origins and axes, hinge ranges), its collision boxes and fingertip spheres
(no meshes), and one position actuator per actuated joint. The MuJoCo world frame is the
object frame O (docs/geometry.md), so an answer's wrist pose (frame ``object``) places the
hand's root link directly. Used by :mod:`offline.physics` to check grasps; ``to_xml()`` of the
returned spec gives the MJCF text for a viewer.

Choices and why:

- **Root welded**: the root link is a child of the world without a joint, i.e. rigidly fixed at
  the wrist pose, as a hand on a stiff arm holding still.
- **Masses** from a uniform density (:data:`LINK_DENSITY`) over each link's boxes and spheres:
  1.2 kg for either hand's boxes (the real Allegro weighs 1.08 kg). The model carries no
  inertia (the importer does not read it), and the hand's own weight is compensated (next).
- **Gravity compensation** on every hand body (``gravcomp = 1``): the hand's controller is
  taken to compensate its own weight (model-based feed-forward, usual on torque-controlled
  hands, and what a stiff position loop amounts to); without it the joints would sag by
  ``m g L / k`` in a direction that changes with the test's gravity direction, and the test
  would measure the links' weight instead of the grasp.
- **Armature and damping** (:data:`JOINT_ARMATURE`, :data:`JOINT_DAMPING`): a distal link's
  inertia about its joint is ~1e-5 kg·m², which with a 2 N·m/rad servo rings at ~450 rad/s,
  too fast for a 1 ms step; a geared motor's reflected inertia (armature) and viscous damping
  make each joint a well-damped servo of ~30 rad/s (damping ratio ~0.8), stable at 1 ms.
- **Actuators**: ``position`` actuators with ``kp`` = the joint stiffness the squeeze posture
  was computed for (torque = kp·(target − q)), no velocity gain (the joint damping is there),
  targets unclamped (a squeeze target may lie past a joint limit; the limit then stops the
  joint, as on the real hand).
- **Contacts**: hand–object only. Hand geoms have ``contype = 1, conaffinity = 0`` and the
  object ``1, 1``, so no two hand geoms ever collide. The service does not model finger–finger
  collisions (docs/geometry.md) and the coarse boxes overlap structurally at knuckles and
  between neighbouring links; letting MuJoCo resolve those would push fingers apart where
  the real links do not touch. :mod:`offline.physics` checks interpenetration statically
  instead. Coulomb friction at every contact; a fingertip's is a soft finger's (``condim =
  4``, torsional friction ``TIP_TORSION``): a fingertip pad presses on a patch, not a point,
  and resists a turn about its normal. Point contacts (``condim = 3``) leave an object held
  by two fingertips (a pinch) free to turn about the line through them, which no real pair
  of fingertips does; every other hand geom keeps point contacts, no rolling friction.
- **The box** spans x ∈ [−w/2, w/2] (the queried width), z ∈ [−below, h] (it continues below
  the grasp plane: a box ending at z = 0 would put the contacts on its bottom edges) and in y
  the contacts' y range plus ``y_margin`` each side; its mass is uniform.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from service.core.hand.model import HandModel, JointSpec, joint_order

LINK_DENSITY = 1500.0  # kg/m³ over the collision boxes and fingertip spheres (~1.2 kg a hand)
TIP_TORSION = 0.005  # m: a fingertip's torsional friction coefficient, MuJoCo's default
JOINT_ARMATURE = 0.002  # kg·m²: reflected rotor inertia of a small geared servo
JOINT_DAMPING = 0.1  # N·m·s/rad: damping ratio ~0.8 at kp 2 N·m/rad and the armature above
OBJECT_BODY = "object"  # the free box's body, joint and geom name
TIP_SUFFIX = "/tip"  # fingertip sphere geoms are named f"{role}{TIP_SUFFIX}"
HAND_RGBA = (0.55, 0.57, 0.62, 1.0)
TIP_RGBA = {
    "thumb": (0.85, 0.2, 0.2, 1.0),
    "index": (0.2, 0.35, 0.85, 1.0),
    "middle": (0.2, 0.7, 0.3, 1.0),
    "ring": (0.95, 0.6, 0.1, 1.0),
}
OBJECT_RGBA = (0.3, 0.8, 0.85, 0.6)


@dataclass(frozen=True)
class SceneSpec:
    """Everything that places and tunes one grasp scene (all in O, SI units).

    ``wrist_pos`` and ``wrist_quat`` ([x, y, z, w], the answer's convention) are the root
    link's pose; ``box_lo``/``box_hi`` the box's corners; ``stiffness`` the actuators' kp.
    """

    wrist_pos: tuple[float, float, float]
    wrist_quat: tuple[float, float, float, float]
    box_lo: tuple[float, float, float]
    box_hi: tuple[float, float, float]
    box_mass: float
    friction: float
    stiffness: float
    timestep: float = 0.001
    impratio: float = 10.0


def urdf_quat(rpy: Sequence[float]) -> list[float]:
    """MuJoCo's [w, x, y, z] of a URDF ``rpy`` (extrinsic roll x, pitch y, yaw z)."""
    x, y, z, w = Rotation.from_euler("xyz", list(rpy)).as_quat()
    return [float(w), float(x), float(y), float(z)]


def _wxyz(quat_xyzw: Sequence[float]) -> list[float]:
    x, y, z, w = (float(v) for v in quat_xyzw)
    return [w, x, y, z]


def box_corners(
    height: float, width: float, contacts: Sequence[Sequence[float]], below: float, margin: float
) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """The test box: the queried width and height, ``below`` under the grasp plane, and the
    contacts' y range widened by ``margin`` each side."""
    ys = [float(c[1]) for c in contacts]
    return (
        (-0.5 * width, min(ys) - margin, -below),
        (0.5 * width, max(ys) + margin, height),
    )


def _add_hand_geoms(body: mujoco.MjsBody, model: HandModel, link: str, friction: float) -> None:
    for k, box in enumerate(b for b in model.boxes if b.link == link):
        body.add_geom(
            name=f"{link}/box{k}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * s for s in box.size],
            pos=list(box.xyz),
            quat=urdf_quat(box.rpy),
            density=LINK_DENSITY,
            contype=1,
            conaffinity=0,
            condim=3,
            friction=[friction, 0.0, 0.0],
            rgba=list(HAND_RGBA),
        )
    for finger in model.fingers:
        tip = finger.tip
        if tip is not None and tip.link == link and finger.role in TIP_RGBA:
            body.add_geom(
                name=f"{finger.role}{TIP_SUFFIX}",
                type=mujoco.mjtGeom.mjGEOM_SPHERE,
                size=[tip.radius, 0.0, 0.0],
                pos=list(tip.centre),
                density=LINK_DENSITY,
                contype=1,
                conaffinity=0,
                condim=4,
                friction=[friction, TIP_TORSION, 0.0],
                rgba=list(TIP_RGBA[finger.role]),
            )


def _add_joint(body: mujoco.MjsBody, spec: JointSpec) -> None:
    axis = np.asarray(spec.axis, dtype=float)
    body.add_joint(
        name=spec.name,
        type=mujoco.mjtJoint.mjJNT_HINGE,
        axis=(axis / np.linalg.norm(axis)).tolist(),
        range=[spec.lower, spec.upper],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=JOINT_ARMATURE,
        damping=JOINT_DAMPING,
    )


def hand_spec(model: HandModel, scene: SceneSpec) -> mujoco.MjSpec:
    """The hand alone, its root welded at the wrist pose, with its position actuators."""
    spec = mujoco.MjSpec()
    spec.modelname = f"{model.name}_grasp"
    spec.compiler.degree = False
    spec.option.timestep = scene.timestep
    spec.option.impratio = scene.impratio
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.gravity = [0.0, 0.0, 0.0]  # the check sets it per direction
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.add_texture(
        name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.95, 0.96, 0.98],
        rgb2=[0.75, 0.78, 0.82], width=64, height=64,
    )  # fmt: skip
    spec.worldbody.add_light(pos=[0.0, -0.3, 0.4], dir=[0.0, 0.6, -0.8])
    root = spec.worldbody.add_body(
        name=model.root_link,
        pos=[float(v) for v in scene.wrist_pos],
        quat=_wxyz(scene.wrist_quat),
        gravcomp=1.0,
    )
    _add_hand_geoms(root, model, model.root_link, scene.friction)
    bodies = {model.root_link: root}
    for joint in joint_order(model):
        body = bodies[joint.parent].add_body(
            name=joint.child, pos=list(joint.xyz), quat=urdf_quat(joint.rpy), gravcomp=1.0
        )
        bodies[joint.child] = body
        if joint.type == "revolute":
            _add_joint(body, joint)
        _add_hand_geoms(body, model, joint.child, scene.friction)
    for name in model.actuated_joint_names:
        actuator = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        actuator.set_to_position(kp=scene.stiffness)
        actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    return spec


def add_box(spec: mujoco.MjSpec, scene: SceneSpec) -> None:
    """The free box to grasp, uniform, at rest and axis-aligned in O."""
    lo, hi = np.asarray(scene.box_lo), np.asarray(scene.box_hi)
    body = spec.worldbody.add_body(name=OBJECT_BODY, pos=(0.5 * (lo + hi)).tolist())
    body.add_freejoint(name=OBJECT_BODY)
    body.add_geom(
        name=OBJECT_BODY,
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=(0.5 * (hi - lo)).tolist(),
        mass=scene.box_mass,
        contype=1,
        conaffinity=1,
        condim=3,
        friction=[scene.friction, 0.0, 0.0],
        rgba=list(OBJECT_RGBA),
    )


def grasp_spec(model: HandModel, scene: SceneSpec) -> mujoco.MjSpec:
    """The hand at its wrist pose and the free box: the scene :mod:`offline.physics` runs."""
    spec = hand_spec(model, scene)
    add_box(spec, scene)
    return spec


def grasp_mjcf(model: HandModel, scene: SceneSpec) -> str:
    """:func:`grasp_spec` as MJCF text (for a viewer: ``python -m mujoco.viewer``)."""
    spec = grasp_spec(model, scene)
    spec.compile()
    return str(spec.to_xml())


__all__ = [
    "JOINT_ARMATURE",
    "JOINT_DAMPING",
    "LINK_DENSITY",
    "OBJECT_BODY",
    "TIP_SUFFIX",
    "SceneSpec",
    "add_box",
    "box_corners",
    "grasp_mjcf",
    "grasp_spec",
    "hand_spec",
    "urdf_quat",
]
