"""Hand models as data: the kinematic tree, collision geometry and the paper's finger roles.

A model is loaded from ``service/hands/<name>.json`` (written once from the public URDF by
:func:`service.core.urdf.hand_from_urdf`), so the service never needs the URDF at run time.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from importlib import resources
from typing import Any

FINGER_ROLES = ("thumb", "index", "middle", "ring")  # the paper's T, I, M, R, in this order


@dataclass(frozen=True)
class JointSpec:
    """One URDF joint: ``origin`` places the child frame in the parent's at zero angle."""

    name: str
    type: str  # "revolute" or "fixed"
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0


@dataclass(frozen=True)
class BoxSpec:
    """A collision box of ``link``: full edge lengths ``size`` centred at ``xyz``/``rpy``."""

    link: str
    size: tuple[float, float, float]
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class FingerSpec:
    """A finger's four actuated joints (the paper's Θ_F-7 … Θ_F-10) and its fingertip link."""

    role: str
    joints: tuple[str, str, str, str]
    tip_link: str


@dataclass(frozen=True)
class HandModel:
    """Everything the solver needs about one hand.

    ``tip_ranges`` are the ranges of the fingertip virtual joints Θ_F-11 (contact angle in the
    distal link's flexion plane, from the pad normal +x towards the tip axis +z) and Θ_F-12
    (out of that plane, towards +y), in radians: ``((lo11, hi11), (lo12, hi12))``.
    """

    name: str
    root_link: str
    reference_joint: str
    tip_radius: float
    joints: tuple[JointSpec, ...]
    fingers: tuple[FingerSpec, ...]
    boxes: tuple[BoxSpec, ...]
    tip_ranges: tuple[tuple[float, float], tuple[float, float]]
    source: dict[str, str] = field(default_factory=dict)

    @property
    def actuated_joint_names(self) -> list[str]:
        """The revolute joints in file order: the order of every joint vector in answers."""
        return [j.name for j in self.joints if j.type == "revolute"]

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

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), indent=1, sort_keys=True) + "\n"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> HandModel:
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
            FingerSpec(role=f["role"], joints=tuple(f["joints"]), tip_link=f["tip_link"])  # type: ignore[arg-type]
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
            tip_radius=float(data["tip_radius"]),
            joints=joints,
            fingers=fingers,
            boxes=boxes,
            tip_ranges=((float(lo11), float(hi11)), (float(lo12), float(hi12))),
            source=dict(data.get("source", {})),
        )
        check_hand_model(model)
        return model

    @classmethod
    def from_json(cls, text: str) -> HandModel:
        return cls.from_dict(json.loads(text))


def _triple(values: Any) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def check_hand_model(model: HandModel) -> None:
    """Raise ``ValueError`` naming the first inconsistency of a model's structure."""
    names = [j.name for j in model.joints]
    if len(set(names)) != len(names):
        raise ValueError(f"hand {model.name!r}: duplicate joint names")
    links = {model.root_link} | {j.child for j in model.joints}
    for j in model.joints:
        if j.parent not in links:
            raise ValueError(f"joint {j.name!r}: parent link {j.parent!r} is not in the tree")
        if j.type not in ("revolute", "fixed"):
            raise ValueError(f"joint {j.name!r}: type {j.type!r} is not supported")
        if j.type == "revolute" and not j.lower < j.upper:
            raise ValueError(f"joint {j.name!r}: limits {j.lower}..{j.upper} are empty")
    roles = tuple(f.role for f in model.fingers)
    if roles != FINGER_ROLES:
        raise ValueError(f"hand {model.name!r}: fingers must be {FINGER_ROLES}, got {roles}")
    for f in model.fingers:
        for name in f.joints:
            if name not in names:
                raise ValueError(f"finger {f.role!r}: unknown joint {name!r}")
        if f.tip_link not in links:
            raise ValueError(f"finger {f.role!r}: unknown tip link {f.tip_link!r}")
    if model.reference_joint not in names:
        raise ValueError(f"reference joint {model.reference_joint!r} is not in the tree")
    for b in model.boxes:
        if b.link not in links:
            raise ValueError(f"collision box on unknown link {b.link!r}")
    if not model.tip_radius > 0:
        raise ValueError(f"tip radius must be > 0, got {model.tip_radius}")


def available_hands() -> list[str]:
    """Names of the hand models shipped with the service."""
    folder = resources.files("service.hands")
    return sorted(
        p.name.removesuffix(".json") for p in folder.iterdir() if p.name.endswith(".json")
    )


def load_hand(name: str) -> HandModel:
    """Load a shipped hand model by name; ``KeyError`` if there is none."""
    if name not in available_hands():
        raise KeyError(f"unknown hand {name!r}; available: {', '.join(available_hands())}")
    text = resources.files("service.hands").joinpath(f"{name}.json").read_text()
    return HandModel.from_json(text)
