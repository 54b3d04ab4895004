"""Bodies of the endpoints a viewer (ours at ``/viewer``, or a user's own) draws from: a hand's
links and collision geometry placed for a joint vector, and the [height, width] map of a table
set. SI units, quaternions ``[x, y, z, w]``, as everywhere (docs/geometry.md)."""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, Field, model_validator

from service.api.schemas import FiniteFloat, ObjectPose, Vector3, _Inbound

Quaternion = Annotated[list[float], Field(description="unit quaternion [x, y, z, w]")]
MAX_JOINTS = 256


# --- POST /hands/{name}/forward_kinematics ---------------------------------------------------


class JointStateIn(_Inbound):
    """Angles by joint name (an answer's ``joints`` or one of its ``postures``, verbatim)."""

    name: Annotated[
        list[Annotated[str, Field(strict=True, min_length=1, max_length=128)]],
        Field(min_length=1, max_length=MAX_JOINTS),
    ]
    position: Annotated[list[FiniteFloat], Field(min_length=1, max_length=MAX_JOINTS)]

    @model_validator(mode="after")
    def _paired(self) -> JointStateIn:
        if len(self.name) != len(self.position):
            raise ValueError(
                f"joints.name has {len(self.name)} entries and joints.position "
                f"{len(self.position)}; give one angle per name"
            )
        return self


class WristIn(ObjectPose):
    """The root link's pose (an answer's ``wrist`` or ``approach.pregrasp_wrist``, verbatim)."""

    frame: Literal["object", "world"] | None = Field(
        None, description="the frame the pose is in; echoed in the answer"
    )
    link: Annotated[str, Field(strict=True, min_length=1, max_length=128)] | None = Field(
        None, description="if given, must be the hand's root link"
    )


class ForwardKinematicsRequest(_Inbound):
    joints: JointStateIn = Field(description="every actuated joint of the hand, any order")
    wrist: WristIn | None = Field(
        None, description="the root link's pose; default: poses in the root link's frame"
    )


class PlacedPose(BaseModel):
    position: Vector3
    orientation: Quaternion


class LinkPose(PlacedPose):
    name: str


class PlacedBox(PlacedPose):
    link: str = Field(description="the link the box is fixed to")
    size: Vector3 = Field(description="full edge lengths along the box's own axes, m")


class PlacedSphere(BaseModel):
    finger: str = Field(description="the finger whose fingertip sphere it is")
    link: str
    radius: float
    position: Vector3 = Field(description="the sphere's centre")


class ForwardKinematicsResponse(BaseModel):
    hand: str
    root_link: str
    frame: str = Field(
        description="the wrist's frame as given (object, world), 'given' for a wrist pose "
        "without one, 'root' without a wrist pose"
    )
    links: list[LinkPose] = Field(description="every link of the URDF tree, parents first")
    boxes: list[PlacedBox] = Field(description="the model's collision boxes (GET /hands/{name})")
    spheres: list[PlacedSphere] = Field(description="the fingertip spheres")


# --- GET /tables/{version}/map ---------------------------------------------------------------


class HeldCheck(BaseModel):
    i: int
    j: int
    height: float
    width: float
    held: bool = Field(description="held in all six gravity directions and no penetration")
    reason: str | None = Field(description="what failed, in words; null if nothing")


class TableMap(BaseModel):
    """Every sample of a table set on its grid: ``[i][j]`` is ``heights[i]``, ``widths[j]``."""

    version: int
    hand: str
    heights: list[float] = Field(description="m, the grid's heights (index i)")
    widths: list[float] = Field(description="m, the grid's widths (index j)")
    feasible: list[list[bool]] = Field(description="the optimal search found a valid grasp")
    region: list[list[int | None]] = Field(description="the partition's region (paper Fig. 8)")
    q: list[list[float | None]] = Field(description="Q of the optimal grasp")
    q_table: list[list[float | None]] = Field(description="Q of the table's answer (Fig. 9)")
    table_valid: list[list[bool]] = Field(description="the table's answer is a valid grasp")
    physics: list[HeldCheck] = Field(description="the build's MuJoCo checks; empty if none")
