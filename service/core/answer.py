"""The ``/grasp`` answer: its schema and the one function that builds it from a solver row.

Shared by the HTTP service and ``python -m offline solve`` so both speak one format. The schema
is a set of ``TypedDict``s: mypy checks that :func:`answer_from_row` builds exactly this shape,
FastAPI documents it as the routes' ``response_model``, and tests validate answers against it
(:data:`ANSWER`); a ``BaseModel`` would cost a validation of our own output per answer, a
sizeable share of a request. Built with plain Python floats, without numpy or scipy objects (a
scipy ``Rotation`` alone costs a sizeable share too); tests check it against scipy and numpy.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal, cast

import orjson
from pydantic import ConfigDict, Field, TypeAdapter, with_config
from typing_extensions import TypedDict

from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import FINGER_ROLES, N_FINGERS
from service.core.kinematics.rotations import (
    Matrix3,
    matrix_from_quaternion,
    quaternion_from_matrix,
)
from service.core.postures.compute import Postures, grasp_postures, many_postures
from service.core.solve import ik, layout
from service.core.solve.configurations import STATUS_TEXT, Configurations

HEIGHT_TOL = ik.HEIGHT_TOL  # as in Configurations.valid and the compiled table path


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class Wrist(TypedDict):
    position: Vector3
    orientation: Annotated[list[float], Field(description="unit quaternion [x, y, z, w]")]
    frame: Literal["object", "world"]
    link: Annotated[str, Field(description="the URDF link the pose is of (the hand's root)")]


class JointState(TypedDict):
    """As ``sensor_msgs/JointState``: names and positions (rad) in the same order."""

    name: list[str]
    position: list[float]


class WristAngles(TypedDict):
    theta_h4: float
    theta_h5: float
    theta_h6: float


class TipAngles(TypedDict):
    theta_11: float
    theta_12: float


class Fingertips(TypedDict):
    thumb: TipAngles
    index: TipAngles
    middle: TipAngles
    ring: TipAngles


class VirtualJoints(TypedDict):
    wrist: WristAngles
    fingertips: Fingertips


class Contact(TypedDict):
    point: Vector3
    fingertip_centre: Vector3


class Contacts(TypedDict):
    thumb: Contact
    index: Contact
    middle: Contact
    ring: Contact


class Quality(TypedDict):
    q: Annotated[float, Field(description="the paper's Q = Q_H · Q_F · Q_h, in [0, 1]")]
    hand: float
    fingertips: float
    height: float


class PostureSet(TypedDict):
    """The three postures of an executable grasp, each over the hand's actuated joints."""

    pregrasp: Annotated[
        JointState,
        Field(description="open: each grasping finger's flexion turned back until its "
              "fingertip is the clearance off its face and the finger clear of the object"),
    ]  # fmt: skip
    grasp: Annotated[JointState, Field(description="the contact posture (= joints)")]
    squeeze: Annotated[
        JointState,
        Field(description="the posture to command: grasp + Jᵀf/k per finger, so that a "
              "position-controlled hand presses with the force at each fingertip"),
    ]  # fmt: skip


class Approach(TypedDict):
    """As ``moveit_msgs/Grasp.pre_grasp_approach``: move the wrist from ``pregrasp_wrist``
    along ``direction`` by ``desired_distance`` (at least ``min_distance``) to the grasp."""

    direction: Annotated[Vector3, Field(description="unit vector, the answer's frame")]
    desired_distance: Annotated[
        float, Field(description="m: from where the whole hand is the clearance above the top")
    ]
    min_distance: Annotated[
        float, Field(description="m: from where the hand's lowest point is at the top")
    ]
    pregrasp_wrist: Wrist


class ExecutionUsed(TypedDict):
    """The execution parameters this answer was made with (the request's or the hand's)."""

    clearance: Annotated[float, Field(description="m, asked of the pre-grasp")]
    force: Annotated[float, Field(description="N per finger; the thumb opposes their sum")]
    stiffness: Annotated[float, Field(description="N·m/rad of the joint position control")]
    pregrasp_clearance: Annotated[
        float, Field(description="m reached (less than asked where a joint limit stops it)")
    ]
    squeeze_clamped: Annotated[
        bool, Field(description="a squeeze joint was held at its limit: less force there")
    ]


class PhysicsSummary(TypedDict):
    """How the build's sampled grasps of the answer's region held in MuJoCo."""

    held_fraction: Annotated[
        float, Field(description="sampled grasps held in all six directions, 0 to 1")
    ]
    directions: Annotated[
        dict[str, float], Field(description="per gravity direction (+x ... -z of O)")
    ]
    samples: int


@with_config(ConfigDict(ser_json_inf_nan="null"))  # JSON has no NaN; an unsolved row has some
class GraspAnswer(TypedDict):
    hand: str
    table_version: Annotated[
        int | None,
        Field(description="the table set answered from (optimal: the one its search also "
              "started from), null without one"),
    ]  # fmt: skip
    region: int | None
    method: Literal["table", "optimal"]
    height: float
    width: float
    wrist: Wrist
    reference_point: Annotated[Vector3, Field(description="P_T-C, in the wrist's frame")]
    joints: JointState
    postures: PostureSet
    approach: Approach
    execution: ExecutionUsed
    physics: Annotated[
        PhysicsSummary | None,
        Field(description="null: the table set's region was not checked (or method optimal)"),
    ]
    virtual_joints: VirtualJoints
    contacts: Contacts
    quality: Quality
    allowed_height: float
    within_limits: bool
    valid: bool
    status: str


ANSWER: TypeAdapter[GraspAnswer] = TypeAdapter(GraspAnswer)


def answer_json(answer: GraspAnswer) -> bytes:
    """The answer as JSON (non-finite floats as null, as JSON has none), by orjson: the
    answer is plain dicts, lists, floats and strings of the schema above, which orjson writes
    in half the time of :data:`ANSWER`'s serialiser (``tests/api/test_grasp.py`` checks
    that the two write the same bytes)."""
    return orjson.dumps(answer, option=orjson.OPT_SERIALIZE_NUMPY)


@dataclass(frozen=True, slots=True)
class Pose:
    """A rigid transform: rotation (row-major 3x3) and translation, metres."""

    rot: Matrix3
    pos: tuple[float, float, float]

    @classmethod
    def from_position_quaternion(cls, position: Sequence[float], quat: Sequence[float]) -> Pose:
        """From a position (3,) and a unit quaternion [x, y, z, w]."""
        rot = matrix_from_quaternion(quat)
        return cls(rot, (float(position[0]), float(position[1]), float(position[2])))

    def apply(self, p: Sequence[float]) -> list[float]:
        r = self.rot
        x, y, z = p
        return [
            r[0] * x + r[1] * y + r[2] * z + self.pos[0],
            r[3] * x + r[4] * y + r[5] * z + self.pos[1],
            r[6] * x + r[7] * y + r[8] * z + self.pos[2],
        ]

    def rotate_vector(self, v: Sequence[float]) -> list[float]:
        r = self.rot
        x, y, z = v
        return [
            r[0] * x + r[1] * y + r[2] * z,
            r[3] * x + r[4] * y + r[5] * z,
            r[6] * x + r[7] * y + r[8] * z,
        ]

    def rotate(self, m: Sequence[float]) -> list[float]:
        """``self.rot @ m`` for a row-major 3x3 ``m``."""
        r = self.rot
        return [
            r[3 * i] * m[j] + r[3 * i + 1] * m[3 + j] + r[3 * i + 2] * m[6 + j]
            for i in range(3)
            for j in range(3)
        ]


def row_valid(row: Sequence[float], height: float) -> bool:
    """``Configurations.valid`` for one row: solved, within limits, the height fits."""
    return bool(ik.is_valid(row[layout.STATUS], row[layout.INLIM], row[layout.HALLOW], height))


def answer_from_row(
    row: Sequence[float],
    height: float,
    width: float,
    *,
    hand: str,
    root_link: str,
    joint_names: list[str],
    method: Literal["table", "optimal"],
    table_version: int | None = None,
    region: int | None = None,
    world_from_object: Pose | None = None,
    postures: Postures,
    execution: Execution,
    physics: PhysicsSummary | None = None,
) -> GraspAnswer:
    """The answer for one solver row (``layout.row_size(joints)`` floats) and its postures;
    positions in O, or in the world frame when ``world_from_object`` is given."""
    rot = layout.WRIST_ROTATION.of(row)
    pos = list(layout.WRIST_POSITION.of(row))
    pre_pos = postures.pregrasp_wrist_position
    direction = postures.approach
    ref = list(layout.REFERENCE.of(row))
    tips = [list(layout.TIP_CENTRES.finger(row, f)) for f in range(N_FINGERS)]
    contacts = [list(layout.CONTACTS.finger(row, f)) for f in range(N_FINGERS)]
    frame: Literal["object", "world"] = "object"
    if world_from_object is not None:
        rot = world_from_object.rotate(rot)
        pos = world_from_object.apply(pos)
        ref = world_from_object.apply(ref)
        tips = [world_from_object.apply(p) for p in tips]
        contacts = [world_from_object.apply(p) for p in contacts]
        pre_pos = world_from_object.apply(pre_pos)
        direction = world_from_object.rotate_vector(direction)
        frame = "world"
    ta = layout.TIP_ANGLES.of(row)
    status = int(row[layout.STATUS])
    orientation = quaternion_from_matrix(rot)
    return {
        "hand": hand,
        "table_version": table_version,
        "region": region,
        "method": method,
        "height": height,
        "width": width,
        "wrist": {"position": pos, "orientation": orientation, "frame": frame, "link": root_link},
        "reference_point": ref,
        "joints": {"name": joint_names, "position": postures.grasp},
        "postures": {
            "pregrasp": {"name": joint_names, "position": postures.pregrasp},
            "grasp": {"name": joint_names, "position": postures.grasp},
            "squeeze": {"name": joint_names, "position": postures.squeeze},
        },
        "approach": {
            "direction": direction,
            "desired_distance": postures.desired_distance,
            "min_distance": postures.min_distance,
            "pregrasp_wrist": {
                "position": pre_pos,
                "orientation": orientation,
                "frame": frame,
                "link": root_link,
            },
        },
        "execution": {
            "clearance": execution.clearance,
            "force": execution.force,
            "stiffness": execution.stiffness,
            "pregrasp_clearance": postures.clearance,
            "squeeze_clamped": postures.squeeze_clamped,
        },
        "physics": physics,
        "virtual_joints": {
            "wrist": {
                "theta_h4": layout.WRIST_ANGLES.at(row, 0),
                "theta_h5": layout.WRIST_ANGLES.at(row, 1),
                "theta_h6": layout.WRIST_ANGLES.at(row, 2),
            },
            "fingertips": cast(
                Fingertips,
                {
                    role: {"theta_11": ta[2 * f], "theta_12": ta[2 * f + 1]}
                    for f, role in enumerate(FINGER_ROLES)
                },
            ),
        },
        "contacts": cast(
            Contacts,
            {
                role: {"point": contacts[f], "fingertip_centre": tips[f]}
                for f, role in enumerate(FINGER_ROLES)
            },
        ),
        "quality": {
            "q": layout.QUALITY.at(row, 0),
            "hand": layout.QUALITY.at(row, 1),
            "fingertips": layout.QUALITY.at(row, 2),
            "height": layout.QUALITY.at(row, 3),
        },
        "allowed_height": row[layout.HALLOW],
        "within_limits": row[layout.INLIM] > 0.5,
        "valid": row_valid(row, height),
        "status": STATUS_TEXT.get(status, f"status {status}"),
    }


def grasp_answers(
    model: HandModel,
    configs: Configurations,
    *,
    method: Literal["table", "optimal"],
    table_version: int | None = None,
    regions: Sequence[int | None] | None = None,
    world_from_object: Pose | None = None,
) -> list[GraspAnswer]:
    """:func:`answer_from_row` for every configuration of a batch, with the hand's default
    execution (an unsolved row's postures are NaN, null in JSON)."""
    names = model.actuated_joint_names
    postures = many_postures(model, configs.rows, configs.heights, configs.widths, model.execution)
    return [
        answer_from_row(
            configs.rows[k].tolist(),
            float(configs.heights[k]),
            float(configs.widths[k]),
            hand=model.name,
            root_link=model.root_link,
            joint_names=names,
            method=method,
            table_version=table_version,
            region=None if regions is None else regions[k],
            world_from_object=world_from_object,
            postures=postures[k],
            execution=model.execution,
        )
        for k in range(configs.n)
    ]


RefusalReason = Literal["outside_grid", "outside_domain", "no_region", "no_valid_configuration"]


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why a size gets no grasp: ``reason`` for programs, ``message`` for people, and
    ``field`` the request field at fault (outside the grid: height or width)."""

    reason: RefusalReason
    message: str
    field: str | None = None


def metres(x: float) -> str:
    """A length for a message: "0.03 m"."""
    return f"{x:.6g} m"


def ungraspable(h: float, w: float, why: str, reason: RefusalReason) -> Refusal:
    """The refusal of a size, with why in words."""
    return Refusal(
        reason, f"an object of height {metres(h)} and width {metres(w)} cannot be grasped: {why}"
    )


def invalid_reason(model: HandModel, row: Sequence[float], h: float) -> str:
    """Why a solved row is not a valid configuration, in words."""
    status = int(row[layout.STATUS])
    if status != ik.OK:
        return STATUS_TEXT.get(status, f"solver status {status}")
    joints = layout.joints(row, len(model.actuated_joint_names))
    for name, q in zip(model.actuated_joint_names, joints, strict=True):
        spec = model.joint(name)
        if not spec.lower - ik.LIMIT_TOL <= q <= spec.upper + ik.LIMIT_TOL:
            return (
                f"joint {name} would be at {q:.4f} rad, outside its range "
                f"[{spec.lower:.4f}, {spec.upper:.4f}]"
            )
    for f, role in enumerate(FINGER_ROLES):
        for k, ((lo, hi), label) in enumerate(zip(model.tip_ranges, ("11", "12"), strict=True)):
            a = layout.TIP_ANGLES.finger(row, f)[k]
            if not lo - ik.LIMIT_TOL <= a <= hi + ik.LIMIT_TOL:
                return (
                    f"the {role}'s contact angle theta_{label} would be {a:.4f} rad, outside "
                    f"[{lo:.4f}, {hi:.4f}]"
                )
    if row[layout.INLIM] <= 0.5:
        return "a joint or fingertip contact angle lies outside its range"
    if row[layout.HALLOW] < h - HEIGHT_TOL:
        return f"only {metres(row[layout.HALLOW])} of free height is left inside the hand"
    return "the configuration is not valid"


def row_answer(
    model: HandModel,
    row: list[float],
    h: float,
    w: float,
    *,
    method: Literal["table", "optimal"],
    table_version: int | None,
    region: int | None,
    pose: Pose | None,
    execution: Execution | None,
    physics: PhysicsSummary | None = None,
    postures: Postures | None = None,
) -> GraspAnswer | Refusal:
    """One solved row as the answer (its postures computed unless given), or why it is not
    a valid configuration."""
    if not row_valid(row, h):
        return ungraspable(h, w, invalid_reason(model, row, h), "no_valid_configuration")
    used = model.execution if execution is None else execution
    if postures is None:
        postures = grasp_postures(model, row, h, w, used)
    return answer_from_row(
        row, h, w, hand=model.name, root_link=model.root_link,
        joint_names=model.actuated_joint_names, method=method, table_version=table_version,
        region=region, world_from_object=pose, postures=postures, execution=used,
        physics=physics,
    )  # fmt: skip
