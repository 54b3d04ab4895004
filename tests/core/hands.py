"""The hands every kinematic test runs over: each shipped hand and each hand made for the tests,
with yourdfpy on its URDF (tests/core/urdf_fk.py)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from service.core.hand.arrays import HandArrays
from service.core.hand.canonical import hand_arrays
from service.core.hand.model import HandModel, available_hands, load_hand
from service.core.hand.urdf import urdf_from_hand
from tests.core.made_hands import made_hands
from tests.core.urdf_fk import UrdfKinematics, load_urdf_text, shipped_kinematics

SHIPPED = available_hands()
MADE = sorted(made_hands())
ALL_HANDS = [*SHIPPED, *MADE]


@dataclass(frozen=True)
class Hand:
    """A hand under test: its model, the kernels' view of it, and yourdfpy on its URDF (the
    shipped URDF file, or for a made hand the URDF ``urdf_from_hand`` writes)."""

    name: str
    model: HandModel
    arrays: HandArrays
    fk: UrdfKinematics
    shipped: bool


@cache
def hand_under_test(name: str) -> Hand:
    if name in SHIPPED:
        model = load_hand(name)
        fk = shipped_kinematics(name)
    else:
        model = made_hands()[name]()
        fk = load_urdf_text(urdf_from_hand(model))
    return Hand(name, model, hand_arrays(model), fk, name in SHIPPED)
