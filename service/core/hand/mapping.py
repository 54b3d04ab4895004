"""The hand mapping file and the URDF + mapping importer.

A hand is its URDF plus a small JSON mapping file (format ``grasp-hand-mapping/1``, documented
in docs/hands.md, JSON Schema in ``service/hands/mapping.schema.json``) that says what the URDF
cannot: which joints form which finger and what each does, the fingertip spheres, the joint
whose origin is P_T-C, the palm normal and finger direction, the fingertip virtual-joint ranges
and collision boxes for links whose URDF collisions are meshes. :func:`hand_from_files` turns
the pair into a :class:`~service.core.hand.model.HandModel`; any problem is one
:class:`HandImportError` whose message names the file and the element.

``python -m service.core.hand.mapping --schema`` prints the schema; ``--write-shipped`` rewrites the
shipped schema and every shipped hand's ``model.json``; ``--check`` fails if any is stale.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from dataclasses import asdict
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, NoReturn

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, StringConstraints, ValidationError
from pydantic import model_validator as _model_validator

from service.core.hand.model import (
    STANDARD_TYPES,
    BoxSpec,
    Execution,
    FingerSpec,
    HandModel,
    JointSpec,
    TipSpec,
    Vec3,
    check_hand_model,
)
from service.core.hand.roles import (
    DEFAULT_GRASP_TYPE,
    DEFAULT_ORDER,
    FINGER_ROLES,
    REST_ROLE,
    THUMB,
    GraspType,
    GraspTypeName,
    declared_type,
)
from service.core.hand.urdf import HandImportError, UrdfHand, read_urdf
from service.core.kinematics.rotations import rpy_product

__all__ = [
    "DEFAULT_TIP_RANGES",
    "MAPPING_FORMAT",
    "HandImportError",
    "HandMapping",
    "hand_from_files",
    "import_shipped",
    "mapping_from_hand",
    "mapping_json_schema",
    "mapping_schema_text",
    "parse_mapping",
    "write_shipped",
]

MAPPING_FORMAT = "grasp-hand-mapping/1"
# Θ_F-11 from -30° (contact behind the pad normal) to 90° (the very tip); Θ_F-12 ±45° sideways.
DEFAULT_TIP_RANGES = ((-math.pi / 6, math.pi / 2), (-math.pi / 4, math.pi / 4))
ORTHOGONALITY_TOLERANCE = 1e-3  # |cos| between palm normal and finger direction
SCHEMA_FILE = "mapping.schema.json"

Vector = tuple[float, float, float]
PositiveVector = tuple[
    Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]
]
Range = tuple[float, float]
Text = Annotated[str, StringConstraints(min_length=1)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True)


class PalmMapping(_Strict):
    """The palm directions that fix the wrist's base rotation, in ``link``'s frame."""

    link: Text | None = Field(
        default=None,
        description="Link whose frame the vectors are in (default root_link); it must be "
        "fixed to root_link (only fixed joints between them).",
    )
    normal: Vector = Field(
        description="Out of the palm, towards a grasped object (any length, not zero)."
    )
    finger_direction: Vector = Field(
        description="Along the straight fingers, from the palm towards the fingertips; "
        "orthogonal to normal within 1e-3 after normalising."
    )


class FingertipRangesMapping(_Strict):
    """Ranges of the fingertip virtual joints, radians."""

    theta_11: Range = Field(
        default=DEFAULT_TIP_RANGES[0],
        description="Θ_F-11: contact angle in the distal link's flexion plane, from the pad "
        "normal (0) towards the tip axis (π/2). Default [-π/6, π/2].",
    )
    theta_12: Range = Field(
        default=DEFAULT_TIP_RANGES[1],
        description="Θ_F-12: contact angle out of the flexion plane. Default [-π/4, π/4].",
    )

    @_model_validator(mode="after")
    def _ordered(self) -> FingertipRangesMapping:
        for key in ("theta_11", "theta_12"):
            lo, hi = getattr(self, key)
            if not -math.pi <= lo < hi <= math.pi:
                raise ValueError(f"{key} [{lo}, {hi}] must satisfy -π <= lower < upper <= π")
        return self


class JointMapping(_Strict):
    """One joint of a finger's chain."""

    name: Text = Field(description="The joint's URDF name (a revolute joint).")
    function: Literal["abduction", "rotation", "flexion"] = Field(
        description="flexion: curls the finger towards the palm normal; abduction: spreads it "
        "sideways; rotation: rolls it about its own length (thumbs)."
    )
    rest: float | None = Field(
        default=None,
        description="Rest angle, radians, within the joint's limits (default 0 clamped into "
        "them). Abduction and rotation joints of index, middle and ring, and every joint of "
        "a rest finger, stay at it.",
    )


class FingertipMapping(_Strict):
    """A fingertip sphere: declared here, or the URDF's sphere collision."""

    link: Text = Field(
        description="The fingertip link: the last joint's child or a link fixed below it."
    )
    centre: Vector | None = Field(
        default=None,
        description="Sphere centre in link's frame, metres (with radius). Absent: the sphere "
        "<collision> of link, or of the first link fixed below it, gives centre and radius.",
    )
    radius: Annotated[float, Field(gt=0)] | None = Field(
        default=None, description="Sphere radius, metres (with centre)."
    )
    pad: Vector | None = Field(
        default=None,
        description="Pad normal in the tip link's frame. Absent: the direction the tip moves "
        "when the finger's last flexion joint turns towards the middle of its range.",
    )

    @_model_validator(mode="after")
    def _together(self) -> FingertipMapping:
        if (self.centre is None) != (self.radius is None):
            raise ValueError('declare "centre" and "radius" together, or neither')
        return self


class FingerMapping(_Strict):
    """One finger: its role, its joint chain from the palm to the tip, its fingertip."""

    name: Text = Field(description="The finger's name (unique), e.g. 'index'.")
    role: Literal["thumb", "index", "middle", "ring", "rest"] = Field(
        description="thumb, index, middle, ring (each exactly once) grasp; 'rest' fingers "
        "stay at their rest posture and are obstacles."
    )
    joints: list[JointMapping] = Field(
        min_length=1, description="The chain, root to tip, each joint a child of the previous."
    )
    fingertip: FingertipMapping | None = Field(
        default=None, description="Required for thumb, index, middle and ring."
    )

    @_model_validator(mode="after")
    def _tip(self) -> FingerMapping:
        if self.role != REST_ROLE and self.fingertip is None:
            raise ValueError(f"a finger with role {self.role!r} needs a fingertip")
        return self


class GraspTypeMapping(_Strict):
    """One grasp type the hand does, with its roles (each absent part: the type's standard
    definition, docs/hands.md)."""

    opposed: Literal["index", "middle", "ring"] | None = Field(
        default=None,
        description="The finger (by role) the thumb opposes: its chain fixes the wrist (steps "
        "ii-iii). Standard: the middle finger (planar, tripod), the index (pinch).",
    )
    on_face: list[Literal["index", "middle", "ring"]] | None = Field(
        default=None,
        description="The fingers (by role) set on the opposed finger's face (step vii): none "
        "for a pinch, one for a tripod, two for the planar grasp. Standard: index and ring "
        "(planar), index (tripod).",
    )
    thumb_centred: bool | None = Field(
        default=None,
        description="The thumb faces the pressing fingers' mean along the fingers' line "
        "rather than the opposed finger. Standard: true for the tripod only.",
    )


class CollisionBoxMapping(_Strict):
    """An extra collision box (for links whose URDF collisions are meshes)."""

    link: Text
    size: PositiveVector = Field(description="Full edge lengths, metres.")
    xyz: Vector = Field(default=(0.0, 0.0, 0.0), description="Centre in link's frame, metres.")
    rpy: Vector = Field(
        default=(0.0, 0.0, 0.0), description="Orientation in link's frame (URDF rpy)."
    )


class SourceMapping(_Strict):
    """Where the hand comes from; copied into the model."""

    urdf: Text | None = Field(
        default=None, description="Where the URDF comes from (repo@commit path)."
    )
    license: Text | None = Field(default=None, description="The URDF's licence (SPDX id or text).")


class ExecutionMapping(_Strict):
    """The hand's defaults for executing a grasp (a request may override each)."""

    clearance: Annotated[float, Field(gt=0, le=0.1)] = Field(
        default=Execution.clearance,
        description="Pre-grasp clearance between each fingertip and its face, metres.",
    )
    force: Annotated[float, Field(gt=0, le=100)] = Field(
        default=Execution.force,
        description="Squeeze: the normal force each finger presses with, newtons (the thumb "
        "opposes their sum).",
    )
    stiffness: Annotated[float, Field(gt=0, le=1000)] = Field(
        default=Execution.stiffness,
        description="The stiffness of the hand's joint position control, N·m/rad.",
    )


class HandMapping(_Strict):
    """A hand mapping file, format grasp-hand-mapping/1 (docs/hands.md)."""

    model_config = ConfigDict(title="grasp-hand-mapping/1")

    schema_: str | None = Field(
        default=None, alias="$schema", description="Optional: the JSON Schema, for editors."
    )
    format: Literal["grasp-hand-mapping/1"] = Field(description="Format and version.")
    name: Annotated[str, StringConstraints(pattern=r"^[a-z0-9_]{1,64}$")] = Field(
        description="The hand's name in the service."
    )
    urdf: Text = Field(description="File name of the URDF beside this file.")
    root_link: Text = Field(
        description="The link whose pose is the answer's wrist pose; the hand is this link "
        "and everything below it."
    )
    reference_joint: Text = Field(description="P_T-C is this joint's origin: the thumb's first.")
    palm: PalmMapping
    fingertip_ranges: FingertipRangesMapping = Field(default_factory=FingertipRangesMapping)
    fingers: list[FingerMapping] = Field(min_length=4)
    collision_boxes: list[CollisionBoxMapping] = Field(default_factory=list)
    execution: ExecutionMapping = Field(default_factory=ExecutionMapping)
    grasp_types: dict[GraspTypeName, GraspTypeMapping] | None = Field(
        default=None,
        description="The grasp types the hand does, each with its roles ({} for the type's "
        "standard roles); planar (the paper's, every hand's default) is required. Absent: "
        "every type, standard roles.",
    )
    source: SourceMapping | None = None

    @_model_validator(mode="after")
    def _roles(self) -> HandMapping:
        roles = [f.role for f in self.fingers]
        for role in FINGER_ROLES:
            where = [f"fingers[{k}]" for k, r in enumerate(roles) if r == role]
            if len(where) != 1:
                raise ValueError(
                    f"fingers: role {role!r} must be given to exactly one finger, found "
                    f"{' and '.join(where) if where else 'none'}"
                )
        names = [f.name for f in self.fingers]
        for k, name in enumerate(names):
            if name in names[:k]:
                raise ValueError(f"fingers[{k}]: the finger name {name!r} is used twice")
        if self.grasp_types is not None and DEFAULT_GRASP_TYPE not in self.grasp_types:
            raise ValueError(
                f"grasp_types: {DEFAULT_GRASP_TYPE!r} (the paper's grasp, every hand's "
                "default) is required"
            )
        for kind in self.declared_types():
            del kind  # declared_types raises on roles that do not fit
        return self

    def declared_types(self) -> tuple[GraspType, ...]:
        """The hand's grasp types with their roles, in the default order."""
        if self.grasp_types is None:
            return STANDARD_TYPES
        out = []
        for name in DEFAULT_ORDER:
            spec = self.grasp_types.get(name)  # type: ignore[call-overload]
            if spec is None:
                continue
            try:
                out.append(
                    declared_type(
                        name, spec.opposed,
                        None if spec.on_face is None else tuple(spec.on_face),
                        spec.thumb_centred,
                    )
                )  # fmt: skip
            except ValueError as exc:
                raise ValueError(f"grasp_types.{name}.{exc}") from None
        return tuple(out)


assert set(FINGER_ROLES) | {REST_ROLE} == {"thumb", "index", "middle", "ring", "rest"}


def _path(loc: tuple[int | str, ...]) -> str:
    text = ""
    for part in loc:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else str(part))
    return text


def parse_mapping(text: str, file: str = "mapping.json") -> HandMapping:
    """Validate a mapping file's text; :class:`HandImportError` lists every problem."""
    try:
        return HandMapping.model_validate_json(text)
    except ValidationError as exc:
        lines = []
        for error in exc.errors():
            message = str(error["msg"]).removeprefix("Value error, ")
            where = _path(tuple(error["loc"]))
            lines.append(f"{file}: {where}: {message}" if where else f"{file}: {message}")
        raise HandImportError("\n".join(lines)) from None


def _unit(v: Vector | np.ndarray, where: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    norm = float(np.linalg.norm(a))
    if norm < 1e-12:
        raise HandImportError(f"{where}: the vector is zero")
    return a / norm


def _vec(a: np.ndarray) -> Vec3:
    return (float(a[0]), float(a[1]), float(a[2]))


class _Importer:
    def __init__(self, urdf: UrdfHand, mapping: HandMapping, urdf_file: str, mapping_file: str):
        self.urdf = urdf
        self.m = mapping
        self.uf = urdf_file
        self.mf = mapping_file
        if mapping.root_link not in urdf.links:
            self.fail("root_link", f"link {mapping.root_link!r} is not in {urdf_file}")
        self.root = mapping.root_link
        self.links = urdf.subtree(self.root)
        below = set(self.links)
        self.joints = tuple(j for j in urdf.joints if j.parent in below)
        self.by_name = {j.name: j for j in self.joints}

    def fail(self, where: str, message: str) -> NoReturn:
        raise HandImportError(f"{self.mf}: {where}: {message}")

    def joint(self, name: str, where: str) -> JointSpec:
        spec = self.by_name.get(name)
        if spec is None:
            if self.urdf.joint(name) is None:
                self.fail(where, f"joint {name!r} is not in {self.uf}")
            self.fail(where, f"joint {name!r} is not below root_link {self.root!r}")
        return spec

    def link(self, name: str, where: str) -> str:
        if name not in self.links:
            if name not in self.urdf.links:
                self.fail(where, f"link {name!r} is not in {self.uf}")
            self.fail(where, f"link {name!r} is not below root_link {self.root!r}")
        return name

    def fixed_path(self, link: str, top: str) -> list[JointSpec] | None:
        """The fixed joints from ``top`` down to ``link``, or None if another joint is between."""
        path: list[JointSpec] = []
        while link != top:
            parent = self.urdf.parent_joint(link)
            if parent is None or parent.type != "fixed":
                return None
            path.append(parent)
            link = parent.parent
        return path[::-1]

    def palm(self) -> tuple[Vec3, Vec3]:
        palm = self.m.palm
        link = self.link(palm.link or self.root, "palm.link")
        path = self.fixed_path(link, self.root)
        if path is None:
            self.fail("palm.link", f"link {link!r} must be fixed to root_link {self.root!r}")
        rotation = np.eye(3)
        for j in path:
            rotation = rotation @ rpy_product(j.rpy)
        f = _unit(palm.finger_direction, f"{self.mf}: palm.finger_direction")
        n = _unit(palm.normal, f"{self.mf}: palm.normal")
        cos = float(n @ f)
        if abs(cos) > ORTHOGONALITY_TOLERANCE:
            self.fail("palm", f"normal and finger_direction are not orthogonal (cos {cos:.4g})")
        n = _unit(n - cos * f, f"{self.mf}: palm.normal")
        return _vec(rotation @ n), _vec(rotation @ f)

    def fingers(self) -> tuple[FingerSpec, ...]:
        owner: dict[str, int] = {}
        specs = []
        for i, finger in enumerate(self.m.fingers):
            where = f"fingers[{i}]"
            chain: list[JointSpec] = []
            rests: list[float] = []
            for k, jm in enumerate(finger.joints):
                spec = self.joint(jm.name, f"{where}.joints[{k}]")
                if spec.type != "revolute":
                    self.fail(
                        f"{where}.joints[{k}]", f"joint {jm.name!r} is {spec.type}, not revolute"
                    )
                if jm.name in owner:
                    self.fail(
                        f"{where}.joints[{k}]",
                        f"joint {jm.name!r} is already in fingers[{owner[jm.name]}]",
                    )
                owner[jm.name] = i
                rest = min(max(0.0, spec.lower), spec.upper) if jm.rest is None else jm.rest
                if not spec.lower <= rest <= spec.upper:
                    self.fail(
                        f"{where}.joints[{k}].rest",
                        f"{rest} is outside the limits [{spec.lower}, {spec.upper}] of {jm.name!r}",
                    )
                chain.append(spec)
                rests.append(rest)
            for parent, child in itertools.pairwise(chain):
                if self.fixed_path(child.parent, parent.child) is None:
                    self.fail(
                        f"{where}.joints",
                        f"{child.name!r} does not follow {parent.name!r} in the chain",
                    )
            functions = tuple(jm.function for jm in finger.joints)
            if finger.role != REST_ROLE:
                if "flexion" not in functions:
                    self.fail(f"{where}.joints", f"a {finger.role} finger needs a flexion joint")
                if self.fixed_path(chain[0].parent, self.root) is None:
                    self.fail(
                        f"{where}.joints[0]",
                        f"joint {chain[0].name!r} must hang from root_link {self.root!r} "
                        "through fixed joints only",
                    )
            tip = None
            if finger.fingertip is not None:
                tip = self.tip(finger.fingertip, chain[-1], f"{where}.fingertip")
            specs.append(
                FingerSpec(
                    name=finger.name,
                    role=finger.role,
                    joints=tuple(j.name for j in chain),
                    functions=functions,
                    rest=tuple(rests),
                    tip=tip,
                )
            )
        return tuple(specs)

    def tip(self, tm: FingertipMapping, last: JointSpec, where: str) -> TipSpec:
        link = self.link(tm.link, f"{where}.link")
        if tm.centre is not None and tm.radius is not None:
            centre, radius = tm.centre, tm.radius
        else:
            link, centre, radius = self.urdf_sphere(link, where)
        if self.fixed_path(link, last.child) is None:
            self.fail(
                f"{where}.link",
                f"link {link!r} is not carried by the finger's last joint {last.name!r}",
            )
        pad = None if tm.pad is None else _vec(_unit(tm.pad, f"{self.mf}: {where}.pad"))
        centre = (float(centre[0]), float(centre[1]), float(centre[2]))
        return TipSpec(link=link, centre=centre, radius=float(radius), pad=pad)

    def urdf_sphere(self, link: str, where: str) -> tuple[str, Vec3, float]:
        """The sphere collision of ``link`` or of the first link fixed below it."""
        frontier = [link]
        while frontier:
            current = frontier.pop(0)
            spheres = [c for c in self.urdf.collisions[current] if c.kind == "sphere"]
            if len(spheres) > 1:
                self.fail(
                    where,
                    f"link {current!r} has {len(spheres)} sphere collisions; "
                    'declare "centre" and "radius"',
                )
            if spheres:
                assert spheres[0].radius is not None
                return current, spheres[0].xyz, spheres[0].radius
            frontier += [j.child for j in self.urdf.child_joints(current) if j.type == "fixed"]
        kinds = {c.kind for c in self.urdf.collisions[link]}
        if kinds == {"mesh"}:
            self.fail(
                where, f'link {link!r} has only mesh collisions; declare "centre" and "radius"'
            )
        self.fail(
            where,
            f"neither link {link!r} nor a link fixed below it has a sphere collision; "
            'declare "centre" and "radius"',
        )

    def boxes(self, tips: set[str]) -> tuple[BoxSpec, ...]:
        boxes = [
            BoxSpec(link=link, size=c.size, xyz=c.xyz, rpy=c.rpy)
            for link in self.links
            for c in self.urdf.collisions[link]
            if c.kind == "box" and c.size is not None
        ]
        for k, b in enumerate(self.m.collision_boxes):
            self.link(b.link, f"collision_boxes[{k}].link")
            boxes.append(BoxSpec(link=b.link, size=b.size, xyz=b.xyz, rpy=b.rpy))
        boxed = {b.link for b in boxes}
        for link in self.links:
            if link in boxed or link in tips:
                continue
            kinds = sorted({c.kind for c in self.urdf.collisions[link]})
            if kinds:
                raise HandImportError(
                    f"{self.uf}: link {link!r} has only {'/'.join(kinds)} collisions; "
                    f"declare collision_boxes for it in {self.mf}"
                )
        return tuple(boxes)

    def model(self) -> HandModel:
        palm_normal, finger_direction = self.palm()
        fingers = self.fingers()
        thumb = next(f for f in fingers if f.role == FINGER_ROLES[THUMB])
        ref = self.m.reference_joint
        if ref != thumb.joints[0]:
            if self.urdf.joint(ref) is None:
                self.fail("reference_joint", f"joint {ref!r} is not in {self.uf}")
            self.fail("reference_joint", f"{ref!r} must be the thumb's first joint")
        tips = {f.tip.link for f in fingers if f.tip is not None}
        ranges = self.m.fingertip_ranges
        model = HandModel(
            name=self.m.name,
            root_link=self.root,
            reference_joint=ref,
            joints=self.joints,
            fingers=fingers,
            boxes=self.boxes(tips),
            tip_ranges=(ranges.theta_11, ranges.theta_12),
            palm_normal=palm_normal,
            finger_direction=finger_direction,
            source={} if self.m.source is None else self.m.source.model_dump(exclude_none=True),
            execution=Execution(**self.m.execution.model_dump()),
            grasp_types=self.m.declared_types(),
        )
        try:
            check_hand_model(model)
        except ValueError as exc:
            raise HandImportError(f"{self.mf}: {exc}") from None
        return model


def hand_from_files(
    urdf_text: str,
    mapping_text: str,
    *,
    urdf_file: str = "hand.urdf",
    mapping_file: str = "mapping.json",
) -> HandModel:
    """Import a hand from its URDF and mapping texts (the file names are for messages)."""
    mapping = parse_mapping(mapping_text, mapping_file)
    urdf = read_urdf(urdf_text, urdf_file)
    return _Importer(urdf, mapping, urdf_file, mapping_file).model()


def mapping_from_hand(model: HandModel, urdf_file: str | None = None) -> str:
    """A mapping for ``model`` and :func:`~service.core.hand.urdf.urdf_from_hand`'s URDF of it.

    Tip spheres are declared (they are also in that URDF); the palm vectors are in the root
    link's frame. ``hand_from_files(urdf_from_hand(m), mapping_from_hand(m)) == m``.
    """
    (lo11, hi11), (lo12, hi12) = model.tip_ranges
    data: dict[str, Any] = {
        "format": MAPPING_FORMAT,
        "name": model.name,
        "urdf": urdf_file or f"{model.name}.urdf",
        "root_link": model.root_link,
        "reference_joint": model.reference_joint,
        "palm": {"normal": model.palm_normal, "finger_direction": model.finger_direction},
        "fingertip_ranges": {"theta_11": [lo11, hi11], "theta_12": [lo12, hi12]},
        "fingers": [
            {
                "name": f.name,
                "role": f.role,
                "joints": [
                    {"name": n, "function": fn, "rest": r}
                    for n, fn, r in zip(f.joints, f.functions, f.rest, strict=True)
                ],
                **(
                    {}
                    if f.tip is None
                    else {
                        "fingertip": {
                            "link": f.tip.link,
                            "centre": f.tip.centre,
                            "radius": f.tip.radius,
                            **({} if f.tip.pad is None else {"pad": f.tip.pad}),
                        }
                    }
                ),
            }
            for f in model.fingers
        ],
    }
    data["execution"] = asdict(model.execution)
    if model.grasp_types != STANDARD_TYPES:
        data["grasp_types"] = {
            t.name: {
                "opposed": FINGER_ROLES[t.opposed],
                "on_face": [FINGER_ROLES[f] for f in t.on_face],
                "thumb_centred": t.thumb_centred,
            }
            for t in model.grasp_types
        }
    if model.source:
        data["source"] = dict(model.source)
    return json.dumps(data, indent=2) + "\n"


def mapping_json_schema() -> dict[str, Any]:
    """The JSON Schema of the mapping file, generated from :class:`HandMapping`."""
    schema = HandMapping.model_json_schema(by_alias=True)
    return {"$schema": "https://json-schema.org/draft/2020-12/schema", **schema}


def mapping_schema_text() -> str:
    """The shipped ``mapping.schema.json``'s expected text."""
    return json.dumps(mapping_json_schema(), indent=2, ensure_ascii=False) + "\n"


def _shipped_folder() -> Any:
    return resources.files("service.hands")


def import_shipped(name: str) -> HandModel:
    """Import a shipped hand afresh from ``service/hands/<name>/``'s mapping and URDF."""
    folder = _shipped_folder().joinpath(name)
    mapping_text = folder.joinpath("mapping.json").read_text()
    urdf_file = parse_mapping(mapping_text, f"{name}/mapping.json").urdf
    return hand_from_files(
        folder.joinpath(urdf_file).read_text(),
        mapping_text,
        urdf_file=f"{name}/{urdf_file}",
        mapping_file=f"{name}/mapping.json",
    )


def shipped_mappings() -> list[str]:
    """Names of the shipped hand folders that have a mapping file."""
    return sorted(
        p.name for p in _shipped_folder().iterdir() if p.joinpath("mapping.json").is_file()
    )


def write_shipped(folder: Path | None = None, *, check: bool = False) -> list[Path]:
    """Rewrite the shipped schema and each hand's ``model.json`` (from its URDF + mapping).

    With ``check``, write nothing and return the files that are stale.
    """
    folder = folder or Path(__file__).resolve().parents[2] / "hands"
    expected = {folder / SCHEMA_FILE: mapping_schema_text()}
    for name in shipped_mappings():
        expected[folder / name / "model.json"] = import_shipped(name).to_json()
    changed = [p for p, text in expected.items() if not p.is_file() or p.read_text() != text]
    if not check:
        for path in changed:
            path.write_text(expected[path])
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m service.core.hand.mapping", description=__doc__
    )
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--schema", action="store_true", help="print the mapping JSON Schema")
    group.add_argument(
        "--write-shipped", action="store_true", help="rewrite the shipped schema and models"
    )
    group.add_argument("--check", action="store_true", help="fail if a shipped file is stale")
    args = parser.parse_args(argv)
    if args.schema:
        sys.stdout.write(mapping_schema_text())
        return 0
    changed = write_shipped(check=args.check)
    for path in changed:
        print(f"{'stale' if args.check else 'wrote'}: {path}")
    return 1 if args.check and changed else 0


if __name__ == "__main__":
    sys.exit(main())
