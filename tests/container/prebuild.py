"""The container tests' images, built before the suite needs them.

scripts/test.sh runs this in the background as soon as the project is installed, so that the
engine's set-up and the image builds (mostly downloads and one kernel compile) overlap the
rest of the set-up and the first tests; the container tests wait for its result rather than
build the images themselves (tests/container/conftest.py, GRASP_CONTAINER_PREBUILD).

    python tests/container/prebuild.py DIR            # build; DIR/result.json says what
    python tests/container/prebuild.py --remove DIR   # remove the images it built

result.json, rewritten as each part is ready: {"engine": ..., "tags": both planned tags}, then
with "image": its tag, then with "postgres": the stand-in's tag; {"unavailable": why} where no
engine can run (the tests skip); with "failed": what went wrong (the tests fail with it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import uuid
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import engine as engine_mod  # this folder, by path: no package import

RESULT = "result.json"


def _write(out: Path, result: dict[str, object]) -> None:
    tmp = out / (RESULT + ".tmp")
    tmp.write_text(json.dumps(result))
    tmp.replace(out / RESULT)  # whole or absent: a reader never sees half of it


def build(out: Path) -> int:
    """The engine, then the service's image, then the PostgreSQL stand-in, result.json
    rewritten after each (the lifecycle test needs only the image)."""
    try:
        engine = engine_mod.detect()
    except engine_mod.EngineUnavailable as exc:
        _write(out, {"unavailable": str(exc)})
        return 0
    suffix = uuid.uuid4().hex[:10]
    image = f"localhost/grasp-service-test:{suffix}"
    postgres = f"localhost/grasp-postgres-standin:{suffix}"
    # the tags first: --remove removes them even if this process is killed mid-build
    result: dict[str, object] = {"engine": dataclasses.asdict(engine), "tags": [image, postgres]}
    _write(out, result)
    try:
        seconds = engine_mod.build_service_image(engine, image)
        print(f"image {image} built in {seconds:.1f} s with {engine.name}", flush=True)
        result["image"] = image
        _write(out, result)
        given = os.environ.get("GRASP_POSTGRES_IMAGE")  # the compose test's own choice
        if given:
            result["postgres"] = given
        else:
            seconds = engine_mod.build_postgres_standin(engine, postgres)
            print(f"PostgreSQL stand-in {postgres} built in {seconds:.1f} s", flush=True)
            result["postgres"] = postgres
    except Exception as exc:  # any failure is the tests' to report, with what it said
        result["failed"] = f"{type(exc).__name__}: {exc}"
    _write(out, result)
    return 0


def remove(out: Path) -> int:
    path = out / RESULT
    if not path.exists():
        return 0
    result = json.loads(path.read_text())
    if "engine" not in result:
        return 0
    engine = engine_mod.engine_from(result["engine"])
    for tag in result.get("tags", []):
        engine.run("rmi", "-f", tag, check=False)
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--remove", action="store_true", help="remove the images DIR names")
    parser.add_argument("dir", type=Path)
    args = parser.parse_args()
    return remove(args.dir) if args.remove else build(args.dir)


if __name__ == "__main__":
    raise SystemExit(main())
