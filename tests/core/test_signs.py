"""Axis signs are data: a hand whose flexion joints close at negative angles (every flexion
axis and its limits flipped) is the same hand, and gets the same grasps with those angles
negated."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from service.core.hand.canonical import hand_arrays
from service.core.hand.model import HandModel, available_hands, load_hand
from service.core.search.optimal import optimal_configurations
from service.core.solve.configurations import solve_configurations

SIZES = [(0.03, 0.05), (0.02, 0.07), (0.04, 0.04)]


def flipped(model: HandModel) -> tuple[HandModel, set[str]]:
    """``model`` with every flexion joint's axis and limits negated; the flipped names."""
    names = {
        n
        for f in model.fingers
        for n, fn in zip(f.joints, f.functions, strict=True)
        if fn == "flexion"
    }
    joints = tuple(
        replace(j, axis=(-j.axis[0], -j.axis[1], -j.axis[2]), lower=-j.upper, upper=-j.lower)
        if j.name in names
        else j
        for j in model.joints
    )
    fingers = tuple(
        replace(
            f, rest=tuple(-r if n in names else r for n, r in zip(f.joints, f.rest, strict=True))
        )
        for f in model.fingers
    )
    return replace(model, name=f"{model.name}_flipped", joints=joints, fingers=fingers), names


@pytest.mark.parametrize("name", available_hands())
def test_a_hand_with_flipped_flexion_axes_gets_the_same_grasps(name: str) -> None:
    model = load_hand(name)
    other, names = flipped(model)
    h = np.array([s[0] for s in SIZES])
    w = np.array([s[1] for s in SIZES])
    a = optimal_configurations(hand_arrays(model), h, w).configurations
    assert a.valid.all()
    # the same reference points give the same grasps, flexion angles negated
    b = solve_configurations(hand_arrays(other), h, w, a.reference_points)
    assert b.valid.all()
    np.testing.assert_allclose(b.quality, a.quality, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(b.tip_angles, a.tip_angles, atol=1e-9)
    np.testing.assert_allclose(b.tip_centres, a.tip_centres, atol=1e-12)
    sign = np.array([-1.0 if n in names else 1.0 for n in model.actuated_joint_names])
    np.testing.assert_allclose(b.joints, a.joints * sign, atol=1e-9)
    np.testing.assert_allclose(b.wrist_position, a.wrist_position, atol=1e-12)
