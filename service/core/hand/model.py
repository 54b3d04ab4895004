"""Hand models as data: the kinematic tree, collision geometry and the paper's finger roles.

A model is what :func:`service.core.hand.mapping.hand_from_files` makes of a hand's URDF and its
mapping file (docs/hands.md). Shipped hands live in ``service/hands/<name>/`` (URDF, mapping,
licence and the model JSON); imported ones in the table store. The solver never needs the URDF
at run time: the model JSON is enough.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from importlib import resources
from typing import Any, TypeVar

from service.core.hand.roles import (
    DEFAULT_GRASP_TYPE,
    DEFAULT_ORDER,
    FINGER_ROLES,
    GRASP_TYPES,
    REST_ROLE,
    GraspType,
    grasp_type,
)

T = TypeVar("T")
MODEL_FORMAT = 2  # version of the model JSON document
JOINT_FUNCTIONS = ("abduction", "rotation", "flexion")

Vec3 = tuple[float, float, float]
STANDARD_TYPES = tuple(GRASP_TYPES[name] for name in DEFAULT_ORDER)


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint: ``origin`` places the child frame in the parent's at zero angle."""

    name: str
    type: str  # "revolute" or "fixed"
    parent: str
    child: str
    xyz: Vec3
    rpy: Vec3
    axis: Vec3 = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0


@dataclass(frozen=True)
class BoxSpec:
    """A collision box of ``link``: full edge lengths ``size`` centred at ``xyz``/``rpy``."""

    link: str
    size: Vec3
    xyz: Vec3
    rpy: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class TipSpec:
    """A fingertip sphere: ``centre`` in ``link``'s frame; ``pad`` the pad normal there, or
    None to derive it (the way the tip moves when its last flexion joint turns positive)."""

    link: str
    centre: Vec3
    radius: float
    pad: Vec3 | None = None


@dataclass(frozen=True)
class FingerSpec:
    """A finger's joint chain, root to tip, with what each joint does and its rest angle.

    ``role`` is one of :data:`FINGER_ROLES` or :data:`REST_ROLE`; abduction and rotation
    joints of index, middle and ring (and every joint of a rest finger) stay at ``rest``.
    """

    name: str
    role: str
    joints: tuple[str, ...]
    functions: tuple[str, ...]
    rest: tuple[float, ...]
    tip: TipSpec | None


@dataclass(frozen=True)
class Execution:
    """How an answer's grasp is executed, the defaults of a hand (a request may override them):
    ``clearance`` (m) between the pre-grasp fingertips and the faces, the normal ``force`` (N)
    each finger presses with in the squeeze (the thumb opposes their sum), and the ``stiffness``
    (N·m/rad) of the hand's joint position control, by which a posture error becomes a torque.
    """

    clearance: float = 0.01
    force: float = 1.0
    stiffness: float = 2.0


@dataclass(frozen=True)
class HandModel:
    """Everything the solver needs about one hand.

    ``tip_ranges`` are the ranges of the fingertip virtual joints Θ_F-11 (contact angle in the
    distal link's flexion plane, from the pad normal towards the tip axis) and Θ_F-12 (out of
    that plane), in radians: ``((lo11, hi11), (lo12, hi12))``. ``palm_normal`` (out of the
    palm, towards a grasped object) and ``finger_direction`` are in the root link's frame.
    """

    name: str
    root_link: str
    reference_joint: str
    joints: tuple[JointSpec, ...]
    fingers: tuple[FingerSpec, ...]
    boxes: tuple[BoxSpec, ...]
    tip_ranges: tuple[tuple[float, float], tuple[float, float]]
    palm_normal: Vec3
    finger_direction: Vec3
    source: dict[str, str] = field(default_factory=dict)
    execution: Execution = field(default_factory=Execution)
    # The grasp types the hand does, in DEFAULT_ORDER, each with its roles (a mapping file's
    # grasp_types; default: every type as roles.GRASP_TYPES defines it).
    grasp_types: tuple[GraspType, ...] = STANDARD_TYPES
    format: int = MODEL_FORMAT

    @property
    def actuated_joint_names(self) -> list[str]:
        """The revolute joints in file order: the order of every joint vector in answers."""
        return list(derived(self, "_actuated_names", _actuated_names))

    @property
    def grasping_fingers(self) -> tuple[FingerSpec, ...]:
        """The four fingers of the paper's grasp, in :data:`FINGER_ROLES` order."""
        return tuple(self.finger(role) for role in FINGER_ROLES)

    @property
    def grasp_type_names(self) -> tuple[str, ...]:
        """The grasp types the hand does, in :data:`~service.core.hand.roles.DEFAULT_ORDER`."""
        return tuple(t.name for t in self.grasp_types)

    def grasp_type(self, name: str) -> GraspType:
        """The hand's grasp type ``name`` with its roles; ``ValueError`` if the hand does not
        do it (or no type has that name)."""
        for kind in self.grasp_types:
            if kind.name == name:
                return kind
        grasp_type(name)  # an unknown name: its own message
        raise ValueError(
            f"hand {self.name!r} does not do the {name} grasp: its types are "
            f"{', '.join(self.grasp_type_names)}"
        )

    def joint(self, name: str) -> JointSpec:
        for spec in self.joints:
            if spec.name == name:
                return spec
        raise KeyError(f"hand {self.name!r} has no joint {name!r}")

    def finger(self, role: str) -> FingerSpec:
        for spec in self.fingers:
            if spec.role == role:
                return spec
        raise KeyError(f"hand {self.name!r} has no finger {role!r}")

    def tip(self, role: str) -> TipSpec:
        tip = self.finger(role).tip
        assert tip is not None  # checked by check_hand_model for the four roles
        return tip

    def rest_positions(self) -> dict[str, float]:
        """Every actuated joint's rest angle (joints no finger lists: 0 clamped into their
        limits, as a mapping's default rest angle)."""
        rest = {
            j.name: min(max(0.0, j.lower), j.upper) for j in self.joints if j.type == "revolute"
        }
        for f in self.fingers:
            rest.update(zip(f.joints, f.rest, strict=True))
        return rest

    def as_dict(self) -> dict[str, Any]:
        data = asdict(self)
        if self.grasp_types == STANDARD_TYPES:  # a model from before types were declared
            del data["grasp_types"]
        return data

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HandModel:
        if data.get("format") != MODEL_FORMAT:
            raise ValueError(
                f"hand model format {data.get('format')!r} is not {MODEL_FORMAT}; "
                "import the hand again from its URDF and mapping"
            )
        joints = tuple(
            JointSpec(
                name=j["name"],
                type=j["type"],
                parent=j["parent"],
                child=j["child"],
                xyz=_triple(j["xyz"]),
                rpy=_triple(j["rpy"]),
                axis=_triple(j["axis"]),
                lower=float(j["lower"]),
                upper=float(j["upper"]),
            )
            for j in data["joints"]
        )
        fingers = tuple(
            FingerSpec(
                name=f["name"],
                role=f["role"],
                joints=tuple(f["joints"]),
                functions=tuple(f["functions"]),
                rest=tuple(float(v) for v in f["rest"]),
                tip=None
                if f["tip"] is None
                else TipSpec(
                    link=f["tip"]["link"],
                    centre=_triple(f["tip"]["centre"]),
                    radius=float(f["tip"]["radius"]),
                    pad=None if f["tip"]["pad"] is None else _triple(f["tip"]["pad"]),
                ),
            )
            for f in data["fingers"]
        )
        boxes = tuple(
            BoxSpec(
                link=b["link"],
                size=_triple(b["size"]),
                xyz=_triple(b["xyz"]),
                rpy=_triple(b["rpy"]),
            )
            for b in data["boxes"]
        )
        (lo11, hi11), (lo12, hi12) = data["tip_ranges"]
        model = cls(
            name=data["name"],
            root_link=data["root_link"],
            reference_joint=data["reference_joint"],
            joints=joints,
            fingers=fingers,
            boxes=boxes,
            tip_ranges=((float(lo11), float(hi11)), (float(lo12), float(hi12))),
            palm_normal=_triple(data["palm_normal"]),
            finger_direction=_triple(data["finger_direction"]),
            source=dict(data.get("source", {})),
            execution=Execution(**data.get("execution", {})),
            grasp_types=tuple(
                GraspType(
                    name=t["name"],
                    opposed=int(t["opposed"]),
                    on_face=tuple(int(f) for f in t["on_face"]),
                    thumb_centred=bool(t["thumb_centred"]),
                    summary=t["summary"],
                )
                for t in data["grasp_types"]
            )
            if "grasp_types" in data
            else STANDARD_TYPES,
        )
        check_hand_model(model)
        return model

    @classmethod
    def from_json(cls, text: str) -> HandModel:
        return cls.from_dict(json.loads(text))


def derived(model: HandModel, key: str, build: Callable[[HandModel], T]) -> T:
    """A value derived from ``model`` once and kept on the model object itself under ``key``
    (not a field: equality and the JSON ignore it; ``dataclasses.replace`` makes a model
    without it), so every view of a hand (the solver's, the kinematics', the postures') is
    built once per model object."""
    cached: T | None = model.__dict__.get(key)
    if cached is None:
        cached = build(model)
        object.__setattr__(model, key, cached)
    return cached


def _actuated_names(model: HandModel) -> tuple[str, ...]:
    return tuple(j.name for j in model.joints if j.type == "revolute")


def _triple(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def joint_order(model: HandModel) -> list[JointSpec]:
    """Joints with every parent before its children (the kernels' link order, minus the root)."""
    links = {model.root_link}
    order: list[JointSpec] = []
    pending = list(model.joints)
    while pending:
        ready = [j for j in pending if j.parent in links]
        if not ready:
            raise ValueError(
                "hand structure not supported: the joint tree is not connected to the root link"
            )
        for j in ready:
            links.add(j.child)
            order.append(j)
            pending.remove(j)
    return order


def link_names(model: HandModel) -> list[str]:
    """Link names in the order of the kernels' link arrays (the root first)."""
    return [model.root_link] + [j.child for j in joint_order(model)]


def check_hand_model(model: HandModel) -> None:
    """Raise ``ValueError`` naming the first inconsistency of a model's structure.

    The kinematic conditions the solver needs (parallel flexion axes, a thumb that can
    oppose) are checked where the canonical frames are derived (:mod:`service.core.hand.canonical`).
    """
    for key, value in asdict(model.execution).items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"hand {model.name!r}: execution {key} {value!r} must be > 0")
    names = [j.name for j in model.joints]
    if len(set(names)) != len(names):
        raise ValueError(f"hand {model.name!r}: duplicate joint names")
    links = {model.root_link} | {j.child for j in model.joints}
    by_name = {j.name: j for j in model.joints}
    for j in model.joints:
        if j.parent not in links:
            raise ValueError(f"joint {j.name!r}: parent link {j.parent!r} is not in the tree")
        if j.type not in ("revolute", "fixed"):
            raise ValueError(f"joint {j.name!r}: type {j.type!r} is not supported")
        if j.type == "revolute" and not j.lower < j.upper:
            raise ValueError(f"joint {j.name!r}: limits {j.lower}..{j.upper} are empty")
    kinds = list(model.grasp_type_names)
    for kind in kinds:
        grasp_type(kind)  # a known type
    if kinds != sorted(set(kinds), key=DEFAULT_ORDER.index) or DEFAULT_GRASP_TYPE not in kinds:
        raise ValueError(
            f"hand {model.name!r}: grasp types {kinds} must be distinct, in the order "
            f"{', '.join(DEFAULT_ORDER)}, and include {DEFAULT_GRASP_TYPE!r} (the paper's "
            "grasp, every hand's default)"
        )
    roles = [f.role for f in model.fingers]
    for role in FINGER_ROLES:
        if roles.count(role) != 1:
            raise ValueError(f"hand {model.name!r}: needs exactly one {role} finger")
    listed: set[str] = set()
    for f in model.fingers:
        where = f"finger {f.name!r}"
        if f.role not in (*FINGER_ROLES, REST_ROLE):
            raise ValueError(f"{where}: role {f.role!r} is not one of {FINGER_ROLES} or 'rest'")
        if not (len(f.joints) == len(f.functions) == len(f.rest)) or not f.joints:
            raise ValueError(f"{where}: joints, functions and rest angles must pair up")
        for name, function, rest in zip(f.joints, f.functions, f.rest, strict=True):
            joint = by_name.get(name)
            if joint is None or joint.type != "revolute":
                raise ValueError(f"{where}: {name!r} is not a revolute joint of the hand")
            if name in listed:
                raise ValueError(f"{where}: joint {name!r} belongs to two fingers")
            listed.add(name)
            if function not in JOINT_FUNCTIONS:
                raise ValueError(f"{where}: joint {name!r} function {function!r} unknown")
            if not joint.lower <= rest <= joint.upper:
                raise ValueError(f"{where}: rest angle {rest} of {name!r} is outside its limits")
        for parent, child in zip(f.joints, f.joints[1:], strict=False):
            if not _descends(by_name, by_name[child], by_name[parent].child):
                raise ValueError(f"{where}: {child!r} does not follow {parent!r} in the chain")
        if f.role in FINGER_ROLES and f.tip is None:
            raise ValueError(f"{where}: a {f.role} finger needs a fingertip sphere")
        if f.tip is not None:
            if f.tip.link not in links:
                raise ValueError(f"{where}: unknown tip link {f.tip.link!r}")
            if not f.tip.radius > 0:
                raise ValueError(f"{where}: tip radius must be > 0, got {f.tip.radius}")
    if model.reference_joint not in names:
        raise ValueError(f"reference joint {model.reference_joint!r} is not in the tree")
    for b in model.boxes:
        if b.link not in links:
            raise ValueError(f"collision box on unknown link {b.link!r}")


def _descends(by_name: dict[str, JointSpec], joint: JointSpec, link: str) -> bool:
    """Whether ``joint`` hangs from ``link`` through fixed joints only."""
    current = joint.parent
    while current != link:
        parent = next((j for j in by_name.values() if j.child == current), None)
        if parent is None or parent.type != "fixed":
            return False
        current = parent.parent
    return True


def _hands_folder() -> Any:
    return resources.files("service.hands")


def available_hands() -> list[str]:
    """Names of the hand models shipped with the service."""
    return sorted(p.name for p in _hands_folder().iterdir() if p.joinpath("model.json").is_file())


def shipped_file(name: str, filename: str) -> str:
    """The text of one file shipped with a hand (its URDF, mapping, licence or model)."""
    if name not in available_hands():
        raise KeyError(f"unknown hand {name!r}; available: {', '.join(available_hands())}")
    return str(_hands_folder().joinpath(name, filename).read_text())


def load_hand(name: str) -> HandModel:
    """Load a shipped hand model by name; ``KeyError`` if there is none."""
    return HandModel.from_json(shipped_file(name, "model.json"))
