"""The grasp answer on the wire: its JSON schema and the one serialiser of grasp answers.

The core answers with one plain dataclass (:class:`service.core.answer.GraspAnswer`);
:func:`to_wire` lays it out as the answer's JSON object and :func:`answer_json` writes it
(orjson). The schema below
is the same answer as ``TypedDict``s: FastAPI documents it as the routes' ``response_model``
(the OpenAPI document), and tests validate the bytes written against it (:data:`ANSWER`). A
``BaseModel`` would validate our own output at every answer, which costs a sizeable share of a
request.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, NotRequired

import orjson
from pydantic import ConfigDict, Field, TypeAdapter, with_config
from typing_extensions import TypedDict

from service.core.answer import GraspAnswer as CoreAnswer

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
    """The grasp type's fingers (``roles``): a pinch has no middle or ring finger here."""

    thumb: TipAngles
    index: TipAngles
    middle: NotRequired[TipAngles]
    ring: NotRequired[TipAngles]


class VirtualJoints(TypedDict):
    wrist: WristAngles
    fingertips: Fingertips


class Contact(TypedDict):
    point: Vector3
    fingertip_centre: Vector3


class Contacts(TypedDict):
    """The grasp type's fingers (``roles``): a pinch has no middle or ring finger here."""

    thumb: Contact
    index: Contact
    middle: NotRequired[Contact]
    ring: NotRequired[Contact]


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
    grasp_type: Annotated[
        str,
        Field(description="the grasp type answered: pinch, tripod or planar (GET /hands/{name})"),
    ]
    roles: Annotated[
        list[str], Field(description="the fingers the grasp type touches the object with")
    ]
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


def to_wire(a: CoreAnswer) -> GraspAnswer:
    """The core's answer in the schema's layout (keys in its order)."""
    wrist: Wrist = {
        "position": a.wrist_position,
        "orientation": a.wrist_orientation,
        "frame": a.frame,
        "link": a.root_link,
    }
    names = a.joint_names
    e, physics, w, q = a.execution, a.physics, a.wrist_angles, a.quality
    return {
        "hand": a.hand,
        "table_version": a.table_version,
        "region": a.region,
        "method": a.method,
        "grasp_type": a.grasp_type,
        "roles": a.roles,
        "height": a.height,
        "width": a.width,
        "wrist": wrist,
        "reference_point": a.reference_point,
        "joints": {"name": names, "position": a.grasp},
        "postures": {
            "pregrasp": {"name": names, "position": a.pregrasp},
            "grasp": {"name": names, "position": a.grasp},
            "squeeze": {"name": names, "position": a.squeeze},
        },
        "approach": {
            "direction": a.approach_direction,
            "desired_distance": a.desired_distance,
            "min_distance": a.min_distance,
            "pregrasp_wrist": {
                "position": a.pregrasp_wrist_position,
                "orientation": a.wrist_orientation,
                "frame": a.frame,
                "link": a.root_link,
            },
        },
        "execution": {
            "clearance": e.clearance,
            "force": e.force,
            "stiffness": e.stiffness,
            "pregrasp_clearance": a.pregrasp_clearance,
            "squeeze_clamped": a.squeeze_clamped,
        },
        "physics": None
        if physics is None
        else {
            "held_fraction": physics.held_fraction,
            "directions": physics.directions,
            "samples": physics.samples,
        },
        "virtual_joints": {
            "wrist": {"theta_h4": w[0], "theta_h5": w[1], "theta_h6": w[2]},
            "fingertips": {  # type: ignore[typeddict-item]
                role: {"theta_11": t[0], "theta_12": t[1]}
                for role, t in zip(a.roles, a.tip_angles, strict=True)
            },
        },
        "contacts": {  # type: ignore[typeddict-item]
            role: {"point": c, "fingertip_centre": t}
            for role, c, t in zip(a.roles, a.contacts, a.tip_centres, strict=True)
        },
        "quality": {"q": q[0], "hand": q[1], "fingertips": q[2], "height": q[3]},
        "allowed_height": a.allowed_height,
        "within_limits": a.within_limits,
        "valid": a.valid,
        "status": a.status,
    }


def _core_answer(value: Any) -> GraspAnswer:
    if isinstance(value, CoreAnswer):
        return to_wire(value)
    raise TypeError(f"{type(value).__name__} is not JSON serialisable")


def answer_json(content: Any) -> bytes:
    """A grasp answer (:class:`service.core.answer.GraspAnswer`), or an answer holding some
    (``POST /grasp/box``'s, a batch's result), as JSON in the schema's layout
    (:func:`to_wire`): non-finite floats as null, as JSON has none. orjson writes the dicts,
    lists, floats and strings as they are; tests check that the bytes are :data:`ANSWER`'s
    serialiser's."""
    return orjson.dumps(
        content,
        default=_core_answer,
        option=orjson.OPT_SERIALIZE_NUMPY | orjson.OPT_PASSTHROUGH_DATACLASS,
    )
