"""A hand's mapping file declares the grasp types it does and the roles of each: the model
keeps them, the solver follows them (checked through yourdfpy on the hand's own URDF), and a
type the hand does not do is refused by name."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from service.core.hand.mapping import HandImportError, hand_from_files, mapping_from_hand
from service.core.hand.model import STANDARD_TYPES, HandModel, load_hand, shipped_file
from service.core.hand.roles import GRASP_TYPES, MIDDLE, THUMB
from service.core.hand.urdf import urdf_from_hand
from service.core.search.optimal import optimal_configurations
from tests.core import reference
from tests.core.urdf_fk import shipped_kinematics

HAND = "allegro_right"
TIP_TOL = 1e-6  # m
# The middle finger pinches; the tripod is left out; the planar grasp keeps its roles.
DECLARED = {"planar": {}, "pinch": {"opposed": "middle"}}


def _mapping(grasp_types: Any) -> str:
    data = json.loads(shipped_file(HAND, "mapping.json"))
    data["grasp_types"] = grasp_types
    return json.dumps(data)


def _hand(grasp_types: Any) -> HandModel:
    data = json.loads(shipped_file(HAND, "mapping.json"))
    urdf = shipped_file(HAND, data["urdf"])
    return hand_from_files(urdf, _mapping(grasp_types))


def test_without_grasp_types_a_hand_does_every_type_with_the_standard_roles() -> None:
    model = load_hand(HAND)
    assert model.grasp_type_names == ("planar", "tripod", "pinch")
    assert model.grasp_types == STANDARD_TYPES
    assert "grasp_types" not in json.loads(model.to_json())  # older models read the same


def test_declared_types_and_roles_are_the_models() -> None:
    model = _hand(DECLARED)
    assert model.grasp_type_names == ("planar", "pinch")
    pinch = model.grasp_type("pinch")
    assert (pinch.opposed, pinch.on_face, pinch.used) == (MIDDLE, (), (THUMB, MIDDLE))
    assert "middle finger" in pinch.summary
    assert model.grasp_type("planar") == GRASP_TYPES["planar"]
    with pytest.raises(ValueError, match="does not do the tripod grasp: its types are planar, "):
        model.grasp_type("tripod")
    assert HandModel.from_json(model.to_json()) == model
    again = hand_from_files(urdf_from_hand(model), mapping_from_hand(model))
    assert again.grasp_types == model.grasp_types


def test_the_solver_takes_the_declared_roles_through_the_urdf() -> None:
    """The declared pinch puts the thumb and the middle fingertip on the two faces (yourdfpy
    on the hand's URDF); the index and ring fingers stay at rest."""
    model = _hand(DECLARED)
    fk = shipped_kinematics(HAND)
    sizes = [(0.01, 0.03), (0.02, 0.05), (0.03, 0.04)]
    c = optimal_configurations(
        model, [h for h, _ in sizes], [w for _, w in sizes], kind="pinch"
    ).configurations
    assert c.valid.sum() >= 2, c.status
    radii = reference.radii(model)
    rest = model.rest_positions()
    names = model.actuated_joint_names
    for s in np.flatnonzero(c.valid).tolist():
        poses = fk.poses(reference.joint_cfg(names, c.joints[s]))
        tips = reference.to_object(
            c.wrist_rotation[s], c.wrist_position[s], reference.tip_centres(model, poses)
        )
        target = reference.targets(c.widths[s], radii)
        for f in (THUMB, MIDDLE):
            assert tips[f, 0] == pytest.approx(target[f, 0], abs=TIP_TOL)
            assert tips[f, 2] == pytest.approx(0.0, abs=TIP_TOL)
        assert abs(tips[MIDDLE, 1]) < TIP_TOL and abs(tips[THUMB, 1]) < TIP_TOL
        for role in ("index", "ring"):
            for joint in model.finger(role).joints:
                assert c.joints[s][names.index(joint)] == pytest.approx(rest[joint], abs=1e-12)


@pytest.mark.parametrize(
    ("grasp_types", "expected"),
    [
        ({"pinch": {}}, "grasp_types: 'planar' (the paper's grasp, every hand's default) is "),
        ({"planar": {}, "pinch": {"on_face": ["ring"]}}, "grasp_types.pinch.on_face: a pinch "
         "sets 0 finger(s) on the opposed finger's face, got 1"),
        ({"planar": {}, "tripod": {"on_face": ["middle"]}}, "grasp_types.tripod.on_face: each "
         "finger once, and not the opposed finger"),
        ({"planar": {}, "pinch": {"opposed": "thumb"}}, "grasp_types.pinch.opposed: Input "
         "should be 'index', 'middle' or 'ring'"),
        ({"planar": {}, "power": {}}, "grasp_types.power.[key]: Input should be 'pinch', "),
    ],
)  # fmt: skip
def test_declarations_that_do_not_fit_name_the_key(grasp_types: Any, expected: str) -> None:
    with pytest.raises(HandImportError) as info:
        _hand(grasp_types)
    assert expected in str(info.value)
