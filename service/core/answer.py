"""A grasp's answer, or the refusal of a size, made from one solver row.

The core answers every question (:mod:`service.core.grasp`) with these plain dataclasses;
the HTTP layer writes them as JSON (:mod:`service.api.wire`, which holds the wire schema,
lays the fields out as its keys and writes them) and ``python -m offline solve`` prints the
same. Built with plain Python floats, without numpy or scipy objects, which cost
more to make and to write per answer; the rotation conversions are
:mod:`service.core.kinematics.rotations`'.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE, FINGER_ROLES, GRASP_TYPES, GraspType
from service.core.kinematics.rotations import (
    Matrix3,
    matrix_from_quaternion,
    quaternion_from_matrix,
)
from service.core.postures.compute import Postures, grasp_postures, many_postures
from service.core.solve import ik, layout
from service.core.solve.configurations import Configurations, status_texts

HEIGHT_TOL = ik.HEIGHT_TOL  # as in Configurations.valid and the compiled table path


@dataclass(frozen=True, slots=True)
class PhysicsSummary:
    """How the build's sampled grasps of a region held in MuJoCo (one per region, shared by
    its answers): in all six gravity directions, per direction, and how many were checked."""

    held_fraction: float
    directions: dict[str, float]
    samples: int


@dataclass(slots=True)
class GraspAnswer:
    """One grasp, every position in ``frame`` (the object frame O, or the caller's world).

    One flat object, cheap to make at every query; :mod:`service.api.wire` writes it as the
    ``/grasp`` answer (and documents that schema). Per-finger lists hold the grasp type's
    fingers (``roles``, in :data:`~service.core.hand.roles.FINGER_ROLES` order); joint lists
    are in ``joint_names``'.
    """

    hand: str
    table_version: int | None  # the table set answered from (optimal: the one it started from)
    region: int | None
    method: Literal["table", "optimal"]
    height: float
    width: float
    frame: Literal["object", "world"]
    root_link: str  # the URDF link the wrist pose is of
    wrist_position: list[float]
    wrist_orientation: list[float]  # unit quaternion [x, y, z, w]
    reference_point: list[float]  # P_T-C
    joint_names: list[str]
    grasp: list[float]  # the contact posture (the answer's joints)
    pregrasp: list[float]
    squeeze: list[float]
    approach_direction: list[float]
    desired_distance: float
    min_distance: float
    pregrasp_wrist_position: list[float]  # its orientation is the wrist's
    execution: Execution  # the one the postures were made with
    pregrasp_clearance: float
    squeeze_clamped: bool
    physics: PhysicsSummary | None
    wrist_angles: list[float]  # Θ_H-4, Θ_H-5, Θ_H-6
    tip_angles: list[list[float]]  # per finger: Θ_F-11, Θ_F-12
    contacts: list[list[float]]  # per finger
    tip_centres: list[list[float]]  # per finger
    quality: list[float]  # q, q_hand, q_fingertips, q_height
    allowed_height: float
    within_limits: bool
    valid: bool
    status: str
    grasp_type: str  # service.core.hand.roles.GRASP_TYPES
    roles: list[str]  # the fingers of the per-finger lists: the grasp type's, in role order

    @property
    def q(self) -> float:
        """The paper's Q = Q_hand · Q_fingertips · Q_height."""
        return self.quality[0]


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
    kind: GraspType = GRASP_TYPES[DEFAULT_GRASP_TYPE],
) -> GraspAnswer:
    """The answer for one solver row (``layout.row_size(joints)`` floats) of grasp type
    ``kind`` and its postures; positions in O, or in the world frame when
    ``world_from_object`` is given."""
    used = kind.used
    rot = layout.WRIST_ROTATION.of(row)
    pos = list(layout.WRIST_POSITION.of(row))
    pre_pos = postures.pregrasp_wrist_position
    direction = postures.approach
    ref = list(layout.REFERENCE.of(row))
    tips = [list(layout.TIP_CENTRES.finger(row, f)) for f in used]
    contacts = [list(layout.CONTACTS.finger(row, f)) for f in used]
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
    status = int(row[layout.STATUS])
    return GraspAnswer(
        hand, table_version, region, method, height, width, frame, root_link, pos,
        quaternion_from_matrix(rot), ref, joint_names, postures.grasp, postures.pregrasp,
        postures.squeeze, direction, postures.desired_distance, postures.min_distance, pre_pos,
        execution, postures.clearance, postures.squeeze_clamped, physics,
        list(layout.WRIST_ANGLES.of(row)),
        [list(layout.TIP_ANGLES.finger(row, f)) for f in used], contacts, tips,
        list(layout.QUALITY.of(row)), row[layout.HALLOW], row[layout.INLIM] > 0.5,
        row_valid(row, height), status_texts(kind).get(status, f"status {status}"), kind.name,
        [FINGER_ROLES[f] for f in used],
    )  # fmt: skip


def grasp_answers(
    model: HandModel,
    configs: Configurations,
    *,
    method: Literal["table", "optimal"],
    table_version: int | None = None,
    regions: Sequence[int | None] | None = None,
    world_from_object: Pose | None = None,
    kind: str = DEFAULT_GRASP_TYPE,
) -> list[GraspAnswer]:
    """:func:`answer_from_row` for every configuration of a batch of grasp type ``kind``,
    with the hand's default execution (an unsolved row's postures are NaN, null in JSON)."""
    names = model.actuated_joint_names
    postures = many_postures(
        model, configs.rows, configs.heights, configs.widths, model.execution, kind
    )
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
            kind=model.grasp_type(kind),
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


def invalid_reason(
    model: HandModel, row: Sequence[float], h: float, kind: str = DEFAULT_GRASP_TYPE
) -> str:
    """Why a solved row of grasp type ``kind`` is not a valid configuration, in words."""
    status = int(row[layout.STATUS])
    if status != ik.OK:
        return status_texts(model.grasp_type(kind)).get(status, f"solver status {status}")
    joints = layout.joints(row, len(model.actuated_joint_names))
    for name, q in zip(model.actuated_joint_names, joints, strict=True):
        spec = model.joint(name)
        if not spec.lower - ik.LIMIT_TOL <= q <= spec.upper + ik.LIMIT_TOL:
            return (
                f"joint {name} would be at {q:.4f} rad, outside its range "
                f"[{spec.lower:.4f}, {spec.upper:.4f}]"
            )
    for f in model.grasp_type(kind).used:
        role = FINGER_ROLES[f]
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
    kind: str = DEFAULT_GRASP_TYPE,
) -> GraspAnswer | Refusal:
    """One solved row of grasp type ``kind`` as the answer (its postures computed unless
    given), or why it is not a valid configuration."""
    if not row_valid(row, h):
        return ungraspable(h, w, invalid_reason(model, row, h, kind), "no_valid_configuration")
    used = model.execution if execution is None else execution
    if postures is None:
        postures = grasp_postures(model, row, h, w, used, kind)
    return answer_from_row(
        row, h, w, hand=model.name, root_link=model.root_link,
        joint_names=model.actuated_joint_names, method=method, table_version=table_version,
        region=region, world_from_object=pose, postures=postures, execution=used,
        physics=physics, kind=model.grasp_type(kind),
    )  # fmt: skip
