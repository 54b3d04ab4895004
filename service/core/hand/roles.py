"""The paper's finger roles (§2.2: T, I, M, R) and the grasp types made of them (§2.1).

This is the one place that names fingers. Everything else reads a finger's role from here:
its position in the per-finger arrays and rows (:data:`FINGER_ROLES` order), and, per grasp
type, the finger the thumb opposes (steps ii–iii), those set on that finger's face after it
(step vii) and the fingers the type leaves out.

The paper (§2.1): "A grasp with any number of fingers can be considered to obtain the wrist
information off-line; it depends on the desired type of grasp." A :class:`GraspType` is that
choice as data; the kernels read it from the hand's arrays (:mod:`service.core.hand.arrays`),
so every type runs the same compiled steps. :data:`GRASP_TYPES` are the standard definitions;
a hand's mapping file may narrow the types it does and give a type its own roles
(:func:`declared_type`), which its model carries (``HandModel.grasp_types``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, get_args

FINGER_ROLES = ("thumb", "index", "middle", "ring")  # the paper's T, I, M, R, in this order
REST_ROLE = "rest"  # an extra finger held at its rest posture (still an obstacle)
N_FINGERS = len(FINGER_ROLES)

THUMB = FINGER_ROLES.index("thumb")
INDEX = FINGER_ROLES.index("index")
MIDDLE = FINGER_ROLES.index("middle")
RING = FINGER_ROLES.index("ring")
MAX_ON_FACE = N_FINGERS - 2  # every finger but the thumb and the opposed one


@dataclass(frozen=True)
class GraspType:
    """Which fingers a grasp uses and the part each plays.

    ``opposed``: the finger the thumb opposes, whose chain through the palm fixes the wrist
    (steps ii–iii). ``on_face``: the fingers then set on the opposed finger's face (step vii).
    ``thumb_centred``: the thumb's contact faces the mean of the pressing fingers' contacts
    along the fingers' line instead of the opposed finger's, so that their pushes and the
    thumb's balance in moment too (a type whose pressing fingers are not symmetric about the
    opposed one). Fingers a type does not use keep their rest posture: they are not scored
    and still count as obstacles.
    """

    name: str
    opposed: int
    on_face: tuple[int, ...]
    thumb_centred: bool
    summary: str

    def __post_init__(self) -> None:
        roles = (THUMB, self.opposed, *self.on_face)
        if len(set(roles)) != len(roles) or not all(0 <= f < N_FINGERS for f in roles):
            raise ValueError(f"grasp type {self.name!r}: every finger takes one role at most")

    @property
    def pressing(self) -> tuple[int, ...]:
        """The fingers on the face opposite the thumb: the thumb balances their push."""
        return (self.opposed, *self.on_face)

    @property
    def used(self) -> tuple[int, ...]:
        """Every finger the type touches the object with, in :data:`FINGER_ROLES` order."""
        return tuple(sorted((THUMB, *self.pressing)))

    @property
    def used_roles(self) -> tuple[str, ...]:
        return tuple(FINGER_ROLES[f] for f in self.used)


GRASP_TYPES = {
    t.name: t
    for t in (
        # The paper's grasp: "the thumb pushing against the middle-finger and the index- and
        # ring-fingers giving additional robustness with coplanar contact points".
        GraspType("planar", MIDDLE, (INDEX, RING), False,
                  "the paper's: the thumb opposing the middle finger, the index and ring "
                  "fingers beside it on its face"),
        GraspType("tripod", MIDDLE, (INDEX,), True,
                  "the thumb opposing the middle and index fingers, side by side on one face"),
        GraspType("pinch", INDEX, (), False,
                  "the thumb opposing the index finger: two contacts"),
    )
}  # fmt: skip
DEFAULT_GRASP_TYPE = "planar"  # the paper's, and the only one before grasp types were data
# Without a grasp type asked, a size gets the first of these whose table takes it: more
# contacts hold more (a higher Q of fewer fingers is not a firmer grasp: Q scores only the
# fingers a type uses).
DEFAULT_ORDER = ("planar", "tripod", "pinch")


def declared_type(
    name: str,
    opposed: str | None = None,
    on_face: tuple[str, ...] | None = None,
    thumb_centred: bool | None = None,
) -> GraspType:
    """Grasp type ``name`` with a hand's own role assignment (a mapping file's
    ``grasp_types``): ``opposed`` and ``on_face`` are role names (:data:`FINGER_ROLES`), each
    absent part the standard definition's. The type keeps its number of contacts (a pinch
    two, a tripod three, the planar grasp four); ``ValueError`` says what does not fit."""
    standard = grasp_type(name)
    if opposed is None and on_face is None and thumb_centred is None:
        return standard
    roles = {role: f for f, role in enumerate(FINGER_ROLES) if f != THUMB}

    def finger(role: str, where: str) -> int:
        if role not in roles:
            raise ValueError(f"{where}: {role!r} is not one of {', '.join(roles)}")
        return roles[role]

    opposed_f = standard.opposed if opposed is None else finger(opposed, "opposed")
    face = standard.on_face if on_face is None else tuple(finger(r, "on_face") for r in on_face)
    if len(face) != len(standard.on_face):
        raise ValueError(
            f"on_face: a {name} sets {len(standard.on_face)} finger(s) on the opposed "
            f"finger's face, got {len(face)}"
        )
    if opposed_f in face or len(set(face)) != len(face):
        raise ValueError("on_face: each finger once, and not the opposed finger")
    centred = standard.thumb_centred if thumb_centred is None else thumb_centred
    if (opposed_f, face, centred) == (standard.opposed, standard.on_face, standard.thumb_centred):
        return standard
    beside = " and ".join(f"the {finger_name(f)}" for f in face)
    summary = f"the thumb opposing the {finger_name(opposed_f)}" + (
        f", {beside} beside it on its face" if face else ": two contacts"
    )
    return GraspType(name, opposed_f, face, centred, summary)


def grasp_type(name: str) -> GraspType:
    """The grasp type called ``name``; ``ValueError`` names the known ones."""
    try:
        return GRASP_TYPES[name]
    except KeyError:
        raise ValueError(f"unknown grasp type {name!r}: one of {', '.join(GRASP_TYPES)}") from None


def finger_name(f: int) -> str:
    """Finger ``f`` in words: "the {finger_name(f)} ..." reads "the thumb", "the ring finger"."""
    role = FINGER_ROLES[f]
    return role if f == THUMB else f"{role} finger"


assert set(DEFAULT_ORDER) == set(GRASP_TYPES) and DEFAULT_ORDER[0] == DEFAULT_GRASP_TYPE
GraspTypeName = Literal["pinch", "tripod", "planar"]  # for schemas and settings
assert set(get_args(GraspTypeName)) == set(GRASP_TYPES)

__all__ = [
    "DEFAULT_GRASP_TYPE",
    "DEFAULT_ORDER",
    "FINGER_ROLES",
    "GRASP_TYPES",
    "INDEX",
    "MAX_ON_FACE",
    "MIDDLE",
    "N_FINGERS",
    "REST_ROLE",
    "RING",
    "THUMB",
    "GraspType",
    "GraspTypeName",
    "declared_type",
    "finger_name",
    "grasp_type",
]
