"""The engine and the image, shared by the container tests (built once per session)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
REPO_ROOT = HERE.parents[1]

# engine.py beside this file, loaded by path so that no import mode or package layout matters.
_spec = importlib.util.spec_from_file_location("grasp_container_engine", HERE / "engine.py")
assert _spec is not None and _spec.loader is not None
engine_mod = importlib.util.module_from_spec(_spec)
sys.modules[_spec.name] = engine_mod
_spec.loader.exec_module(engine_mod)


@pytest.fixture(scope="session")
def engine() -> Any:
    try:
        return engine_mod.detect()
    except engine_mod.EngineUnavailable as exc:
        pytest.skip(str(exc))


@pytest.fixture(scope="session")
def image(engine: Any) -> Iterator[str]:
    """GRASP_CONTAINER_IMAGE, or the Dockerfile built from GRASP_CONTAINER_CONTEXT (default:
    the repository), removed after the session (its build cache layers stay)."""
    given = os.environ.get("GRASP_CONTAINER_IMAGE")
    if given:
        yield given
        return
    context = Path(os.environ.get("GRASP_CONTAINER_CONTEXT", str(REPO_ROOT)))
    tag = f"localhost/grasp-service-test:{uuid.uuid4().hex[:10]}"
    start = time.monotonic()
    proc = subprocess.run(
        engine.build_argv("-t", tag, "-f", str(context / "Dockerfile"), str(context)),
        env=engine.environ(),
        capture_output=True,
        text=True,
        timeout=1800,
        check=False,
    )
    output = proc.stdout + proc.stderr
    assert proc.returncode == 0, "image build failed:\n" + output[-6000:]
    print(f"image {tag} built in {time.monotonic() - start:.1f} s with {engine.name}")
    try:
        yield tag
    finally:
        engine.run("rmi", "-f", tag, check=False)
