"""The ``/grasp`` answer: its schema and the one function that builds it from a solver row.

Shared by the HTTP service and ``python -m offline solve`` so both speak one format. The schema
is a set of ``TypedDict``s: mypy checks that :func:`answer_from_row` builds exactly this shape,
FastAPI documents it as the routes' ``response_model``, and tests validate answers against it
(:data:`ANSWER`); a ``BaseModel`` would cost a validation of our own output per answer, a
tenth of a request. Built with plain Python floats, without numpy or scipy objects (a scipy
``Rotation`` alone is ~30 µs); tests check it against scipy and numpy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Annotated, Literal

import orjson
from pydantic import ConfigDict, Field, TypeAdapter, with_config
from typing_extensions import TypedDict

from service.core.hand.model import Execution, HandModel
from service.core.postures.compute import Postures, many_postures
from service.core.solve import ik
from service.core.solve.configurations import STATUS_TEXT, Configurations

Matrix3 = tuple[float, float, float, float, float, float, float, float, float]  # row-major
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
        x, y, z, w = quat
        rot = (
            1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
            2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
            2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
        )  # fmt: skip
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


def quaternion_from_matrix(m: Sequence[float]) -> list[float]:
    """[x, y, z, w] of an orthonormal row-major 3x3 ``m``; scipy's choice of sign.

    The method of ``scipy.spatial.transform.Rotation.from_matrix``: the largest of the
    diagonal and the trace picks the numerically safe formula.
    """
    trace = m[0] + m[4] + m[8]
    decision = (m[0], m[4], m[8], trace)
    choice = max(range(4), key=decision.__getitem__)
    if choice == 3:
        q = [m[7] - m[5], m[2] - m[6], m[3] - m[1], 1 + trace]
    else:
        i = choice
        j = (i + 1) % 3
        k = (j + 1) % 3
        q = [0.0, 0.0, 0.0, 0.0]
        q[i] = 1 - trace + 2 * m[4 * i]
        q[j] = m[3 * j + i] + m[3 * i + j]
        q[k] = m[3 * k + i] + m[3 * i + k]
        q[3] = m[3 * k + j] - m[3 * j + k]
    norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if norm == 0.0:  # an unsolved row carries no rotation: report the identity
        return [0.0, 0.0, 0.0, 1.0]
    return [c / norm for c in q]


def row_valid(row: Sequence[float], height: float) -> bool:
    """``Configurations.valid`` for one row: solved, within limits, the height fits."""
    return bool(ik.is_valid(row[ik.STATUS], row[ik.INLIM], row[ik.HALLOW], height))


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
    """The answer for one solver row (``ik.row_size(joints)`` floats) and its postures;
    positions in O, or in the world frame when ``world_from_object`` is given."""
    rot = row[ik.WROT : ik.WROT + 9]
    pos = list(row[ik.WPOS : ik.WPOS + 3])
    pre_pos = postures.pregrasp_wrist_position
    direction = postures.approach
    ref = list(row[ik.REF : ik.REF + 3])
    tips = [list(row[ik.TIPS + 3 * f : ik.TIPS + 3 * f + 3]) for f in range(4)]
    contacts = [list(row[ik.CONT + 3 * f : ik.CONT + 3 * f + 3]) for f in range(4)]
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
    ta = row[ik.TANG : ik.TANG + 8]
    status = int(row[ik.STATUS])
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
                "theta_h4": row[ik.WANG],
                "theta_h5": row[ik.WANG + 1],
                "theta_h6": row[ik.WANG + 2],
            },
            "fingertips": {
                "thumb": {"theta_11": ta[0], "theta_12": ta[1]},
                "index": {"theta_11": ta[2], "theta_12": ta[3]},
                "middle": {"theta_11": ta[4], "theta_12": ta[5]},
                "ring": {"theta_11": ta[6], "theta_12": ta[7]},
            },
        },
        "contacts": {  # FINGER_ROLES order
            "thumb": {"point": contacts[0], "fingertip_centre": tips[0]},
            "index": {"point": contacts[1], "fingertip_centre": tips[1]},
            "middle": {"point": contacts[2], "fingertip_centre": tips[2]},
            "ring": {"point": contacts[3], "fingertip_centre": tips[3]},
        },
        "quality": {
            "q": row[ik.QUAL],
            "hand": row[ik.QUAL + 1],
            "fingertips": row[ik.QUAL + 2],
            "height": row[ik.QUAL + 3],
        },
        "allowed_height": row[ik.HALLOW],
        "within_limits": row[ik.INLIM] > 0.5,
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
