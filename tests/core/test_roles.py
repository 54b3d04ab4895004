"""Fingers are data: only the definition of roles names a finger or counts them."""

from __future__ import annotations

import ast
import itertools
from pathlib import Path

import pytest

from service.core.hand.roles import (
    DEFAULT_GRASP_TYPE,
    FINGER_ROLES,
    GRASP_TYPES,
    N_FINGERS,
    THUMB,
    GraspType,
    grasp_type,
)
from service.core.solve import layout

CORE = Path(__file__).resolve().parents[2] / "service" / "core"
# the mapping file's JSON Schema spells the roles out (a Literal) and checks it against roles
DEFINES_ROLES = {CORE / "hand" / "roles.py", CORE / "hand" / "mapping.py"}


def _string_constants(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    docstrings = {
        id(node.body[0].value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
        and node.body
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Constant)
    }
    return [
        (node.lineno, node.value)
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant) and isinstance(node.value, str)
        and id(node) not in docstrings
    ]  # fmt: skip


def test_no_core_module_but_the_roles_names_a_finger() -> None:
    named = [
        f"{path.relative_to(CORE)}:{line}: {value!r}"
        for path in sorted(CORE.rglob("*.py"))
        if path not in DEFINES_ROLES
        for line, value in _string_constants(path)
        if value in FINGER_ROLES
    ]
    assert not named, named


def test_roles_are_positions_in_the_finger_order() -> None:
    assert len(FINGER_ROLES) == N_FINGERS and FINGER_ROLES[THUMB] == "thumb"


def test_the_grasp_types_are_the_papers_a_tripod_and_a_pinch() -> None:
    planar = GRASP_TYPES[DEFAULT_GRASP_TYPE]
    assert DEFAULT_GRASP_TYPE == "planar"
    # the paper: the thumb pushing against the middle finger, index and ring on its face
    assert FINGER_ROLES[planar.opposed] == "middle"
    assert {FINGER_ROLES[f] for f in planar.on_face} == {"index", "ring"}
    assert planar.used == tuple(range(N_FINGERS)) and not planar.thumb_centred
    assert grasp_type("pinch").used_roles == ("thumb", "index")
    assert grasp_type("tripod").used_roles == ("thumb", "index", "middle")
    assert grasp_type("tripod").thumb_centred
    for kind in GRASP_TYPES.values():
        assert set(kind.pressing) == set(kind.used) - {THUMB}


def test_a_grasp_type_gives_each_finger_one_role_and_unknown_names_are_refused() -> None:
    with pytest.raises(ValueError, match="one role"):
        GraspType("bad", THUMB, (), False, "the thumb opposing itself")
    with pytest.raises(ValueError, match=r"unknown grasp type 'power'.*pinch"):
        grasp_type("power")


def test_the_row_layout_is_contiguous_and_sized_by_the_fingers() -> None:
    fields = [
        layout.WRIST_POSITION, layout.WRIST_ROTATION, layout.WRIST_ANGLES, layout.TIP_ANGLES,
        layout.TIP_CENTRES, layout.CONTACTS, layout.QUALITY, layout.ALLOWED_HEIGHT,
        layout.STATUS_FIELD, layout.IN_LIMITS, layout.REFERENCE,
    ]  # fmt: skip
    assert fields[0].start == 0
    assert all(a.stop == b.start for a, b in itertools.pairwise(fields))
    assert fields[-1].stop == layout.Q0 and layout.row_size(16) == layout.Q0 + 16
    for per_finger in (layout.TIP_ANGLES, layout.TIP_CENTRES, layout.CONTACTS):
        assert per_finger.size == per_finger.per_finger * N_FINGERS
    row = list(range(layout.row_size(3)))
    assert layout.CONTACTS.finger(row, N_FINGERS - 1) == row[layout.CONTACTS.stop - 3 :][:3]
    assert layout.joints(row, 3) == row[-3:]
