"""Request and response bodies, per resource; inbound and outbound kept apart.

Units are SI (metres, radians), quaternions ``[x, y, z, w]`` (docs/geometry.md). Inbound numbers are
strict: a JSON string, boolean or null where a number belongs is refused, and so are NaN and
±Infinity literals (which Python's JSON parser would otherwise accept).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    ConfigDict,
    Field,
    TypeAdapter,
    WithJsonSchema,
    field_validator,
)
from pydantic_core import PydanticCustomError
from typing_extensions import TypedDict

from service.api.errors import ErrorBody
from service.api.wire import GraspAnswer
from service.core.hand.roles import GraspTypeName

# A quaternion whose norm is off by more than this is refused rather than normalised: 1e-3
# passes float32 round-off and 4-decimal quaternions, and catches a wrong order or a typo.
QUATERNION_NORM_TOLERANCE = 1e-3

# The longest length a body may give, m; above it a length is 422 out_of_range naming the field.
# Far beyond every size the service answers (the tables' grids and the optimal search end at
# 1 m, service.core.grasp.MAX_OPTIMAL_SIZE; a perceived box's edges may be longer, up to a
# room's), and small enough that every product and sum of lengths the core forms (a box's
# volume, its edges in mm) stays far inside float range: 1e308 overflowed them.
MAX_LENGTH = 1000.0


def _at_most_max_length(value: float) -> float:
    if value > MAX_LENGTH:
        limit = {"le": f"{MAX_LENGTH:g}"}
        raise PydanticCustomError("out_of_range", "must be at most {le} m", limit)
    return value


PositiveLength = Annotated[
    float,
    Field(
        strict=True, gt=0, allow_inf_nan=False, description="metres, finite, > 0, ≤ 1000",
        json_schema_extra={"maximum": MAX_LENGTH},
    ),
    AfterValidator(_at_most_max_length),
]  # fmt: skip
FiniteFloat = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Vector3 = list[float]
Method = Literal["table", "optimal"]


class _Inbound(BaseModel):
    model_config = ConfigDict(extra="forbid")


# --- POST /grasp -----------------------------------------------------------------------------


class ObjectPose(_Inbound):
    """Pose of the object frame O in the caller's world frame."""

    position: Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
    orientation: Annotated[
        list[FiniteFloat],
        Field(min_length=4, max_length=4, description="unit quaternion [x, y, z, w]"),
    ]

    @field_validator("orientation")
    @classmethod
    def _unit(cls, q: list[float]) -> list[float]:
        norm = math.sqrt(math.fsum(c * c for c in q))
        if not abs(norm - 1.0) <= QUATERNION_NORM_TOLERANCE:
            raise ValueError(f"must be a unit quaternion [x, y, z, w]; its norm is {norm:.6g}")
        return [c / norm for c in q]


Clearance = Annotated[float, Field(strict=True, gt=0, le=0.1, allow_inf_nan=False)]
Force = Annotated[float, Field(strict=True, gt=0, le=100, allow_inf_nan=False)]
Stiffness = Annotated[float, Field(strict=True, gt=0, le=1000, allow_inf_nan=False)]


class ExecutionOptions(_Inbound):
    """How to execute the grasp; each absent field takes the hand's default
    (``GET /hands/{name}``: ``execution``)."""

    clearance: Clearance | None = Field(
        None, description="m between each pre-grasp fingertip and its face, ≤ 0.1"
    )
    force: Force | None = Field(
        None, description="N each finger presses with (the thumb: their sum), ≤ 100"
    )
    stiffness: Stiffness | None = Field(
        None, description="N·m/rad of the hand's joint position control, ≤ 1000"
    )


class GraspRequest(_Inbound):
    height: PositiveLength
    width: PositiveLength
    hand: Annotated[str, Field(strict=True, min_length=1, max_length=64)] | None = Field(
        None, description="a stored hand (GET /hands); default: the server's default hand"
    )
    method: Method = Field(
        "table", description="table: the active table set's surfaces; optimal: full search"
    )
    grasp_type: GraspTypeName | None = Field(
        None,
        description="pinch (thumb and index), tripod (thumb, index and middle) or planar (the "
        "paper's four fingers); default: the first of planar, tripod, pinch whose active table "
        "set takes the size (GET /hands/{name} lists them)",
    )
    object_pose: ObjectPose | None = Field(
        None, description="if given, the wrist pose is returned in the same world frame"
    )
    execution: ExecutionOptions | None = Field(
        None, description="pre-grasp clearance, squeeze force and joint stiffness"
    )


# --- POST /grasp/box -------------------------------------------------------------------------


class BoxIn(_Inbound):
    """An oriented box as perception gives it: edge lengths along its own axes and its pose."""

    size: Annotated[list[PositiveLength], Field(min_length=3, max_length=3)] = Field(
        description="edge lengths along the box's x, y, z axes, m"
    )
    pose: ObjectPose = Field(description="the box centre and axes in the caller's world frame")


class SupportIn(_Inbound):
    """A plane the hand must not go through: the free side is normal · p ≥ offset."""

    normal: Annotated[list[FiniteFloat], Field(min_length=3, max_length=3)]
    offset: FiniteFloat = Field(0.0, description="m, along the normal from the world origin")

    @field_validator("normal")
    @classmethod
    def _direction(cls, n: list[float]) -> list[float]:
        norm = math.sqrt(math.fsum(c * c for c in n))
        if not norm > 1e-9:
            raise ValueError("must have a non-zero length")
        return [c / norm for c in n]


MAX_BOX_CANDIDATES = 24


class BoxGraspRequest(_Inbound):
    box: BoxIn
    hand: Annotated[str, Field(strict=True, min_length=1, max_length=64)] | None = Field(
        None, description="a stored hand (GET /hands); default: the server's default hand"
    )
    support: SupportIn | None = Field(
        None, description="e.g. the table the box stands on: no hand link may cross it"
    )
    grasp_type: GraspTypeName | None = Field(
        None,
        description="only this grasp type; default: every type with an active table set, "
        "ranked planar, then tripod, then pinch (more contacts first), each type's grasps in "
        "its own rank order",
    )
    max_candidates: Annotated[int, Field(strict=True, ge=1, le=MAX_BOX_CANDIDATES)] = Field(
        5, description=f"how many ranked grasps to answer, 1 to {MAX_BOX_CANDIDATES}"
    )
    symmetric: Literal["dedupe", "all"] = Field(
        "dedupe",
        description="dedupe: one grasp per way of taking the box (its 180° symmetries give "
        "the same grasp mirrored); all: every mirrored variant that passes",
    )
    execution: ExecutionOptions | None = None


class BoxAxes(TypedDict):
    width: Annotated[str, Field(description="the box axis along the grasp's width")]
    approach_face: Annotated[str, Field(description="the face the palm approaches, e.g. +z")]
    thumb_face: Annotated[str, Field(description="the width face the thumb presses on")]


class BoxCandidate(TypedDict):
    rank: int
    grasp_type: Annotated[str, Field(description="pinch, tripod or planar")]
    box_axes: BoxAxes
    depth: Annotated[float, Field(description="m from the approached face to the grasp plane")]
    width: float
    q: float
    support_clearance: Annotated[
        float | None, Field(description="m, the hand's least height above the support plane")
    ]
    slide: Annotated[
        float,
        Field(description="m along the fingers' line from the face's middle: a grasp slid "
              "away from the support plane that would cross it centred"),
    ]  # fmt: skip
    answer: GraspAnswer


class BoxGraspResponse(TypedDict):
    hand: str
    table_version: Annotated[
        int, Field(description="the first candidate's table set (each answer names its own)")
    ]
    count: int
    considered: Annotated[
        int,
        Field(
            description="ways of taking the box enumerated (24 per grasp type searched: a "
            "later type only while fewer than max_candidates grasps were found)"
        ),
    ]
    candidates: list[BoxCandidate]


# --- POST /grasp/batch -----------------------------------------------------------------------


class GraspBatchRequest(_Inbound):
    items: Annotated[
        list[Any],
        WithJsonSchema(
            {
                "type": "array",
                "items": {"$ref": "#/components/schemas/GraspRequest"},
                "description": "objects as POST /grasp bodies; method must be 'table'",
            }
        ),
    ]


class BatchResult(TypedDict):
    index: Annotated[int, Field(description="the item's position in the request")]
    status: Annotated[int, Field(description="the status POST /grasp would answer for it")]
    answer: GraspAnswer | None
    error: ErrorBody | None


class GraspBatchResponse(TypedDict):
    count: int
    succeeded: Annotated[int, Field(description="results with status 200")]
    results: Annotated[list[BatchResult], Field(description="one per item, in request order")]


@dataclass(frozen=True)
class BatchSerialiser:
    """The batch answer's schema as serialisers: the envelope and one result."""

    envelope_type: TypeAdapter[GraspBatchResponse]
    item: TypeAdapter[BatchResult]

    def envelope(self, count: int, succeeded: int) -> bytes:
        """``{"count": ..., "succeeded": ..., "results": []}`` with no results."""
        return self.envelope_type.dump_json({"count": count, "succeeded": succeeded, "results": []})


BATCH_RESULTS = BatchSerialiser(TypeAdapter(GraspBatchResponse), TypeAdapter(BatchResult))


# --- hands -----------------------------------------------------------------------------------


class FingertipOut(BaseModel):
    link: str = Field(description="the link the fingertip sphere is fixed to")
    radius: float = Field(description="m")


class GraspTypeOut(BaseModel):
    name: GraspTypeName
    roles: list[str] = Field(description="the fingers it touches the object with")
    description: str
    active_table_version: int | None = Field(description="the table set served; null: none")


class HandSummary(BaseModel):
    name: str
    root_link: str = Field(description="the URDF link the answers' wrist pose is the pose of")
    joints: list[str] = Field(description="the actuated joints, in the order of every answer")
    fingertips: dict[str, FingertipOut] = Field(description="per role: thumb, index, middle, ring")
    shipped: bool = Field(description="shipped with the service; false: imported")
    default: bool = Field(description="the hand of requests that name none (GRASP_DEFAULT_HAND)")
    active_table_version: int | None = Field(
        description="the table set served of the default grasp type (planar); null: none"
    )
    grasp_types: list[GraspTypeOut] = Field(
        description="the grasp types the hand can take and the table set served for each"
    )


class JointOut(BaseModel):
    name: str
    type: str
    parent: str
    child: str
    xyz: list[float]
    rpy: list[float]
    axis: list[float]
    lower: float
    upper: float


class TipOut(BaseModel):
    link: str
    centre: list[float] = Field(description="the sphere's centre in the link's frame, m")
    radius: float = Field(description="m")
    pad: list[float] | None = Field(description="the pad normal in the link's frame; null: derived")


class FingerOut(BaseModel):
    name: str
    role: str = Field(description="thumb, index, middle, ring, or rest (held at rest)")
    joints: list[str] = Field(description="the finger's joint chain, root to tip")
    functions: list[str] = Field(description="per joint: abduction, rotation or flexion")
    rest: list[float] = Field(description="per joint: its rest angle, rad")
    tip: TipOut | None


class BoxOut(BaseModel):
    link: str
    size: list[float]
    xyz: list[float]
    rpy: list[float]


class ExecutionDefaults(BaseModel):
    clearance: float = Field(description="m between each pre-grasp fingertip and its face")
    force: float = Field(description="N each finger presses with in the squeeze")
    stiffness: float = Field(description="N·m/rad of the joint position control")


class HandDetail(BaseModel):
    name: str
    root_link: str = Field(description="the URDF link the answers' wrist pose is the pose of")
    reference_joint: str = Field(description="its origin is the reference point P_T-C")
    actuated_joints: list[str] = Field(description="the order of every answer's joint vector")
    joints: list[JointOut] = Field(description="every URDF joint of the model, fixed ones too")
    fingers: list[FingerOut]
    fingertips: dict[str, FingertipOut] = Field(description="per role: thumb, index, middle, ring")
    boxes: list[BoxOut]
    tip_ranges: list[list[float]] = Field(
        description="ranges of the fingertip virtual joints Θ_F-11 and Θ_F-12, rad"
    )
    palm_normal: list[float] = Field(description="out of the palm, in the root link's frame")
    finger_direction: list[float] = Field(description="in the root link's frame")
    execution: ExecutionDefaults = Field(description="defaults of a request's execution")
    source: dict[str, str]
    shipped: bool = Field(description="shipped with the service; false: imported")
    default: bool = Field(description="the hand of requests that name none (GRASP_DEFAULT_HAND)")
    active_table_version: int | None = Field(
        description="the table set served of the default grasp type (planar); null: none"
    )
    grasp_types: list[GraspTypeOut] = Field(
        description="the grasp types the hand can take and the table set served for each"
    )


# --- table sets ------------------------------------------------------------------------------


class TableSetSummary(BaseModel):
    version: int
    hand: str
    grasp_type: str = Field(description="the grasp type of the set: pinch, tripod or planar")
    status: str
    active: bool
    created_at: datetime
    finished_at: datetime | None
    n_samples: int
    n_feasible: int
    n_regions: int
    job_id: str | None
    grid: dict[str, Any] | None = Field(description="{height|width: [min, max, step]} m")


class TableSetDetail(TableSetSummary):
    hand_sha256: str
    params: dict[str, Any]
    stats: dict[str, Any] | None
    timings: dict[str, Any] | None
    domain: dict[str, Any] | None
    partition: dict[str, Any] | None
    physics: dict[str, Any] | None = Field(
        description="the build's MuJoCo checks: held fractions overall, per gravity direction "
        "and per region, the first failures with reasons, the parameters; null: not checked"
    )
    error: str | None


class RegionOut(BaseModel):
    index: int
    bounds: dict[str, Any]
    coef_x: list[float] = Field(description="W_x: h², w², h·w, h, w, 1 (m)")
    coef_y: list[float]
    coef_z: list[float]
    max_error: dict[str, Any]
    rms_error: dict[str, Any]
    n_samples: int


class SampleOut(BaseModel):
    i: int
    j: int
    height: float
    width: float
    feasible: bool
    status: int
    region: int | None
    reference_point: list[float | None] | None
    q: float
    q_hand: float
    q_fingertips: float
    q_height: float
    allowed_height: float | None
    joints: list[float | None] | None
    q_table: float | None
    table_valid: bool | None


class SamplePage(BaseModel):
    version: int
    offset: int
    limit: int
    total: int
    items: list[SampleOut]


# --- admin -----------------------------------------------------------------------------------


MAX_GRID_SAMPLES = 1_000_000


class RebuildRequest(_Inbound):
    """Build parameters; omitted ones take the server's (resolution, workers) or the
    builder's defaults."""

    hand: Annotated[str, Field(strict=True, min_length=1, max_length=64)] | None = None
    grasp_type: GraspTypeName | None = Field(
        default=None,
        description="the grasp type to build a table set of (default: planar, the paper's)",
    )
    resolution: PositiveLength | None = None
    height_min: PositiveLength | None = None
    height_max: PositiveLength | None = None
    width_min: PositiveLength | None = None
    width_max: PositiveLength | None = None
    threshold: PositiveLength | None = Field(default=None, description="fit error threshold, m")
    workers: Annotated[int, Field(strict=True, ge=1, le=256)] | None = None
    physics_samples: Annotated[int, Field(strict=True, ge=0, le=100_000)] | None = Field(
        default=None,
        description="grasps checked in MuJoCo, at least one per region (0: none; default 400)",
    )
    min_held_fraction: Annotated[float, Field(strict=True, ge=0, le=1)] | None = Field(
        default=None,
        description="publish only if this fraction of them held in all 6 directions (0.9)",
    )
    activate: Annotated[bool, Field(strict=True)] = Field(
        default=True,
        description="serve the set once published; false: publish it ready, keep the active one",
    )


class JobOut(BaseModel):
    id: str
    hand: str
    state: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    message: str | None
    error: str | None
    params: dict[str, Any]
    pid: int | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    heartbeat_at: datetime | None
    table_set_version: int | None


class ActivateResponse(BaseModel):
    hand: str
    version: int
    previous_version: int | None


# --- operations ------------------------------------------------------------------------------


class Health(BaseModel):
    status: Literal["ok"]


class Ready(BaseModel):
    status: Literal["ready"]
    tables: dict[str, int] = Field(description="hand → active table version")


class BuildBrief(BaseModel):
    id: str
    state: Literal["queued", "running", "succeeded", "failed", "cancelled"]
    progress: float
    message: str | None
    error: str | None
    finished_at: datetime | None


class NotReady(BaseModel):
    """503 from /readyz: the error body plus the default hand's newest build."""

    error: Literal["warming_up", "no_table"]
    message: str
    field: None = None
    build: BuildBrief | None = Field(description="the default hand's newest build job")
    retry_in_seconds: float | None = Field(
        description="when the failed default build is started again; null: not planned"
    )
