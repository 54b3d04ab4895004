"""Hands made for the tests from shipped ones, so that nothing can special-case a shipped hand.

Each is a :class:`HandModel` built with ``dataclasses.replace`` (not through the importer) and
checked by the model's own consistency check; its URDF for the independent kinematics is
written by :func:`service.core.hand.urdf.urdf_from_hand`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from service.core.hand.model import (
    FingerSpec,
    HandModel,
    JointSpec,
    Vec3,
    check_hand_model,
    load_hand,
)
from service.core.hand.roles import REST_ROLE


def _vec(v: np.ndarray | Vec3) -> Vec3:
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def _checked(model: HandModel) -> HandModel:
    check_hand_model(model)
    again = HandModel.from_json(model.to_json())
    assert again == model
    return again


def rescaled(base: str, scale: float, prefix: str) -> HandModel:
    """``base`` with every joint origin, box and fingertip sphere scaled by ``scale`` and every
    joint and link name prefixed with ``prefix``."""
    model = load_hand(base)

    def rename(name: str) -> str:
        return prefix + name

    def grow(v: Vec3) -> Vec3:
        return _vec(np.asarray(v) * scale)

    joints = tuple(
        replace(
            j, name=rename(j.name), parent=rename(j.parent), child=rename(j.child), xyz=grow(j.xyz)
        )
        for j in model.joints
    )
    fingers = tuple(
        replace(
            f,
            joints=tuple(rename(n) for n in f.joints),
            tip=None
            if f.tip is None
            else replace(
                f.tip,
                link=rename(f.tip.link),
                centre=grow(f.tip.centre),
                radius=f.tip.radius * scale,
            ),
        )
        for f in model.fingers
    )
    boxes = tuple(
        replace(b, link=rename(b.link), size=grow(b.size), xyz=grow(b.xyz)) for b in model.boxes
    )
    return _checked(
        replace(
            model,
            name=prefix + base,
            root_link=rename(model.root_link),
            reference_joint=rename(model.reference_joint),
            joints=joints,
            fingers=fingers,
            boxes=boxes,
            source={"made": f"tests/core/made_hands.py: {base} x{scale}"},
        )
    )


def _subtree(model: HandModel, first: JointSpec) -> list[JointSpec]:
    """``first`` and every joint below its child link, in file order."""
    links = {first.child}
    below = [first]
    for j in model.joints:
        if j.parent in links:
            links.add(j.child)
            below.append(j)
    return below


def with_rest_finger(base: str, rest: Callable[[JointSpec, str], float]) -> HandModel:
    """``base`` with a fifth finger, ``little``: a copy of the ring finger as far beyond the
    ring as the ring is beyond the middle, held at ``rest(joint, function)`` (an obstacle only)."""
    model = load_hand(base)
    ring = model.finger("ring")
    middle = model.finger("middle")
    first_ring = model.joint(ring.joints[0])
    first_middle = model.joint(middle.joints[0])
    assert first_ring.parent == first_middle.parent and first_ring.rpy == first_middle.rpy

    def rename(name: str) -> str:
        return "little_" + name

    copied = []
    for j in _subtree(model, first_ring):
        parent = j.parent if j is first_ring else rename(j.parent)
        xyz = j.xyz
        if j is first_ring:
            xyz = _vec(2 * np.asarray(first_ring.xyz) - np.asarray(first_middle.xyz))
        copied.append(
            replace(j, name=rename(j.name), parent=parent, child=rename(j.child), xyz=xyz)
        )
    links = {j.child for j in _subtree(model, first_ring)}
    boxes = tuple(replace(b, link=rename(b.link)) for b in model.boxes if b.link in links)
    little = FingerSpec(
        name="little",
        role=REST_ROLE,
        joints=tuple(rename(n) for n in ring.joints),
        functions=ring.functions,
        rest=tuple(
            float(np.clip(rest(model.joint(n), fn), model.joint(n).lower, model.joint(n).upper))
            for n, fn in zip(ring.joints, ring.functions, strict=True)
        ),
        tip=None,
    )
    return _checked(
        replace(
            model,
            name=base + "_little",
            joints=(*model.joints, *copied),
            fingers=(*model.fingers, little),
            boxes=(*model.boxes, *boxes),
            source={"made": f"tests/core/made_hands.py: {base} with a rest finger"},
        )
    )


def made_hands() -> dict[str, Callable[[], HandModel]]:
    """Name → maker of every test-made hand."""
    return {
        "big_allegro_right": lambda: rescaled("allegro_right", 1.25, "big_"),
        "leap_right_little": lambda: with_rest_finger(
            "leap_right", lambda j, fn: 0.7 if fn == "flexion" else 0.1
        ),
    }
