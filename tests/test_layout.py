"""The core's tree reads as the paper's pipeline: each folder says which part it is."""

from __future__ import annotations

import ast
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "service" / "core"


def test_each_core_folder_names_its_part_of_the_paper() -> None:
    folders = sorted(p.parent for p in CORE.glob("*/__init__.py"))
    assert len(folders) >= 6, folders
    for folder in folders:
        doc = ast.get_docstring(ast.parse((folder / "__init__.py").read_text()))
        assert doc and "paper" in doc, f"{folder.name}/__init__.py: no docstring naming the paper"


def test_the_core_has_one_entry_per_question() -> None:
    from service.core import grasp

    for name in ("table_grasp", "table_grasps", "optimal_grasp", "box_grasps"):
        assert callable(getattr(grasp, name)) and name in grasp.__all__
