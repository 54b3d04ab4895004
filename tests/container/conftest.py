"""The engine and the image, shared by the container tests (built once per session)."""

from __future__ import annotations

import importlib.util
import os
import sys
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
STANDIN_TAG = "localhost/grasp-postgres-standin:bookworm"
REPO_ROOT = HERE.parents[1]

# engine.py beside this file, loaded by path so that no import mode or package layout matters.
_spec = importlib.util.spec_from_file_location("grasp_container_engine", HERE / "engine.py")
assert _spec is not None and _spec.loader is not None
engine_mod = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = engine_mod
_spec.loader.exec_module(engine_mod)


# Set by scripts/test.sh: tests/container/prebuild.py builds the images there in the background.
PREBUILD = os.environ.get("GRASP_CONTAINER_PREBUILD")


def _prebuilt(needs: str) -> dict[str, Any]:
    assert PREBUILD is not None
    try:
        return engine_mod.prebuilt(Path(PREBUILD), needs)
    except engine_mod.BuildFailed as exc:
        pytest.fail(str(exc))


@pytest.fixture(scope="session")
def engine() -> Any:
    if PREBUILD:
        result = _prebuilt("engine")
        if "unavailable" in result:
            pytest.skip(result["unavailable"])
        return engine_mod.engine_from(result["engine"])
    try:
        return engine_mod.detect()
    except engine_mod.EngineUnavailable as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="session")
def image(engine: Any) -> Iterator[str]:
    """GRASP_CONTAINER_IMAGE, the image prebuild.py built (GRASP_CONTAINER_PREBUILD; scripts/
    test.sh removes it), or the Dockerfile built from GRASP_CONTAINER_CONTEXT (default: the
    repository), removed after the session (its build cache layers stay)."""
    given = os.environ.get("GRASP_CONTAINER_IMAGE")
    if given:
        yield given
        return
    if PREBUILD:
        result = _prebuilt("image")
        if "image" not in result:
            pytest.fail(result.get("failed", "prebuild.py built no image"))
        yield result["image"]
        return
    context = Path(os.environ.get("GRASP_CONTAINER_CONTEXT", str(REPO_ROOT)))
    tag = f"localhost/grasp-service-test:{uuid.uuid4().hex[:10]}"
    try:
        seconds = engine_mod.build_service_image(engine, tag, context)
    except engine_mod.BuildFailed as exc:
        pytest.fail(f"image build failed: {exc}")
    print(f"image {tag} built in {seconds:.1f} s with {engine.name}")
    try:
        yield tag
    finally:
        engine.run("rmi", "-f", tag, check=False)


@pytest.fixture(scope="session")
def postgres_image(engine: Any) -> str:
    """GRASP_POSTGRES_IMAGE, the stand-in prebuild.py built, or the stand-in built now
    (tests/container/postgres/: Debian's postgresql on the service's base image)."""
    given = os.environ.get("GRASP_POSTGRES_IMAGE")
    if given:
        return given
    if PREBUILD:
        result = _prebuilt("postgres")
        if "postgres" not in result:
            pytest.fail(result.get("failed", "prebuild.py built no PostgreSQL stand-in"))
        return str(result["postgres"])
    tag = STANDIN_TAG
    try:
        seconds = engine_mod.build_postgres_standin(engine, tag)
    except engine_mod.BuildFailed as exc:
        pytest.fail(f"stand-in build failed: {exc}")
    print(f"PostgreSQL stand-in {tag} ready in {seconds:.1f} s")
    return tag
