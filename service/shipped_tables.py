"""The table sets shipped with the service, and the digest that ties each to the code that
built it.

Why: a fresh store imports the published set of a hand at the server's first start instead of
building it (DESIGN's offline part is done once, by the project's own build:
``scripts/ship-tables.sh``). A shipped set is used only if it is what this code would build:
its hand model is the stored hand's, and its ``build_digest`` is :func:`build_digest` of the
running code, which covers every module a build runs (the core and the offline builder, their
code but not their comments or docstrings) and the versions of the numerical libraries. Any
change there makes the server build instead, and ``tests/test_shipped_tables.py`` fail until
the sets are shipped again.
"""

from __future__ import annotations

import ast
import hashlib
import json
import logging
from dataclasses import dataclass
from functools import lru_cache
from importlib import metadata
from pathlib import Path
from typing import Any

from sqlalchemy.orm import Session, sessionmaker

from service.core.hand.roles import DEFAULT_GRASP_TYPE, DEFAULT_ORDER
from service.store import repository
from service.store.jobs import lock_job_creation
from service.store.transfer import TableSetFile, import_table_set, read_table_set_file

log = logging.getLogger("service")

ROOT = Path(__file__).resolve().parents[1]
SHIPPED_DIR = Path(__file__).resolve().parent / "tablesets"
MANIFEST = SHIPPED_DIR / "manifest.json"
# What a build runs: the core, and the offline steps from the sweep to the MuJoCo checks.
BUILD_SOURCES = ("service/core", "offline/build.py", "offline/sweep.py", "offline/partition.py",
                 "offline/validate.py", "offline/physics.py", "offline/physics_build.py",
                 "offline/grid.py", "offline/mjcf.py", "offline/workers.py")  # fmt: skip
NUMERICAL_LIBRARIES = ("numpy", "scipy", "numba", "llvmlite", "mujoco")


def _code_of(path: Path) -> str:
    """The module's code without comments, docstrings or formatting."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            value = body[0].value
            if isinstance(value, ast.Constant) and isinstance(value.value, str):
                body[:1] = [] if len(body) > 1 else [ast.Pass()]
    return ast.unparse(tree)


# Compute nothing a table holds, so edits to them need no new shipped sets: the warm-up
# compiles kernels; the box search reads tables (a build never calls it).
NOT_BUILD_SOURCES = ("service/core/warmup.py", "service/core/box/")


def build_files() -> list[Path]:
    files: list[Path] = []
    for entry in BUILD_SOURCES:
        path = ROOT / entry
        files.extend(sorted(path.rglob("*.py")) if path.is_dir() else [path])
    return [f for f in files if not _left_out(f.relative_to(ROOT).as_posix())]


def _left_out(name: str) -> bool:
    return any(name == s or (s.endswith("/") and name.startswith(s)) for s in NOT_BUILD_SOURCES)


@lru_cache(maxsize=1)
def build_digest() -> str:
    """SHA-256 over the build's code (:data:`BUILD_SOURCES`) and numerical libraries."""
    digest = hashlib.sha256()
    for path in build_files():
        digest.update(path.relative_to(ROOT).as_posix().encode() + b"\0")
        digest.update(_code_of(path).encode() + b"\0")
    for name in NUMERICAL_LIBRARIES:
        try:
            version = metadata.version(name)
        except metadata.PackageNotFoundError:
            version = "absent"
        digest.update(f"{name}=={version}\0".encode())
    return digest.hexdigest()


@dataclass(frozen=True)
class ShippedSet:
    """One manifest entry: the file of a hand's shipped set of one grasp type and what it was
    built from."""

    hand: str
    grasp_type: str
    path: Path
    sha256: str
    size: int
    build_digest: str
    hand_sha256: str
    summary: dict[str, Any]


def manifest() -> dict[tuple[str, str], ShippedSet]:
    """The shipped sets by (hand, grasp type) (none when the package ships no manifest)."""
    if not MANIFEST.is_file():
        return {}
    entries = json.loads(MANIFEST.read_text(encoding="utf-8"))["sets"]
    sets = [
        ShippedSet(
            e["hand"],
            e.get("grasp_type", DEFAULT_GRASP_TYPE),
            SHIPPED_DIR / e["file"],
            e["sha256"],
            e["size"],
            e["build_digest"],
            e["hand_sha256"],
            e.get("summary", {}),
        )
        for e in entries
    ]
    return {(s.hand, s.grasp_type): s for s in sets}


def file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def why_not_usable(entry: ShippedSet, hand_model_json: str) -> str | None:
    """Why this code would not serve ``entry`` for a hand stored with ``hand_model_json``;
    None if it would."""
    if entry.build_digest != build_digest():
        return "it was built by other code (its build digest differs from this code's)"
    if entry.hand_sha256 != repository.model_sha256(hand_model_json):
        return "it was built with another model of the hand"
    if not entry.path.is_file() or file_sha256(entry.path) != entry.sha256:
        return f"its file {entry.path.name} is missing or does not match the manifest"
    return None


def import_shipped_sets(
    factory: sessionmaker[Session], hands: list[str]
) -> dict[tuple[str, str], int]:
    """Import and activate each shipped set of ``hands`` whose grasp type the store serves no
    set of and that this code would build as shipped; {(hand, grasp type): version}."""
    shipped = manifest()
    imported: dict[tuple[str, str], int] = {}
    for hand in hands:
        for kind in DEFAULT_ORDER:  # the paper's first: a fresh store's set 1
            entry = shipped.get((hand, kind))
            version = None if entry is None else _import_one(factory, entry)
            if version is not None:
                imported[(hand, kind)] = version
    return imported


def _import_one(factory: sessionmaker[Session], entry: ShippedSet) -> int | None:
    """The version ``entry`` was imported as; None where it is not imported."""
    hand, kind = entry.hand, entry.grasp_type
    where = {"hand": hand, "grasp_type": kind}
    with factory() as session:  # a restart: served already, no lock taken
        if repository.active_version(session, hand, kind) is not None:
            return None
        why = why_not_usable(entry, repository.get_hand(session, hand).model_json)
    if why is not None:
        log.warning("shipped table set not imported", extra={**where, "reason": why})
        return None
    data: TableSetFile = read_table_set_file(entry.path)
    with factory.begin() as session:
        # Replicas or workers starting together: one imports, the others then see it.
        lock_job_creation(session)
        if repository.active_version(session, hand, kind) is not None:
            return None
        version = import_table_set(session, data)
    log.info("imported the shipped table set", extra={**where, "version": version})
    return version
