"""Behaviour snapshot: the service's answers to a fixed set of queries, to compare two commits.

Builds a coarse table set of each of three hands with the project's own builder (a fresh
SQLite store), serves it through the app's HTTP routes in-process, and records every answer to
1,000 random sizes, 200 random boxes (with and without a support plane) and 50 optimal queries
per hand. ``compare`` says whether two snapshots are identical to a tolerance. Run from the
repository root, before and after a change::

    .venv/bin/python bench/answers_snapshot.py record /tmp/before.json
    .venv/bin/python bench/answers_snapshot.py record /tmp/after.json
    .venv/bin/python bench/answers_snapshot.py compare /tmp/before.json /tmp/after.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
from fastapi.testclient import TestClient
from scipy.spatial.transform import Rotation

from offline.build import BuildParams, run_build
from offline.grid import GridSpec
from service.api.app import create_app
from service.settings import Settings

HANDS = ("allegro_right", "allegro_left", "leap_right")
STEP = 0.005
SIZES, BOXES, OPTIMAL = 1000, 200, 50
SEED = 20261222


def _queries(rng: np.random.Generator) -> dict[str, list[dict[str, Any]]]:
    # most of them inside the hands' feasible domains, some beyond them and beyond the grid
    heights = rng.uniform(STEP, 0.1, SIZES).round(6)
    widths = rng.uniform(0.01, 0.13, SIZES).round(6)
    heights[::10] = rng.uniform(0.1, 0.25, heights[::10].size).round(6)
    sizes = [{"height": float(h), "width": float(w)} for h, w in zip(heights, widths, strict=True)]
    boxes = []
    for n in range(BOXES):
        size = rng.uniform(0.015, 0.25, 3).round(6)
        quat = Rotation.random(random_state=int(rng.integers(1 << 31))).as_quat()
        body: dict[str, Any] = {
            "box": {
                "size": [float(s) for s in size],
                "pose": {
                    "position": [float(x) for x in rng.uniform(-0.3, 0.3, 3).round(6)],
                    "orientation": [float(q) for q in quat],
                },
            },
            "max_candidates": 24,
            "symmetric": "all" if n % 2 else "dedupe",
        }
        if n % 4 < 2:  # upright on a table under its centre
            body["box"]["pose"]["orientation"] = [0.0, 0.0, 0.0, 1.0]
            body["box"]["pose"]["position"][2] = float(size[2] / 2)
            body["support"] = {"normal": [0.0, 0.0, 1.0], "offset": 0.0}
        boxes.append(body)
    optimal = [
        {"height": float(h), "width": float(w), "method": "optimal"}
        for h, w in rng.uniform(0.01, 0.12, (OPTIMAL, 2)).round(6)
    ]
    return {"sizes": sizes, "boxes": boxes, "optimal": optimal}


def _build(url: str) -> None:
    grid = GridSpec(STEP, 0.2, STEP, STEP, 0.2, STEP)
    for hand in HANDS:
        params = BuildParams(
            hand=hand, grid=grid, workers=2, off_grid_samples=50, physics_samples=20
        )
        run_build(params, url)


def record(out: Path) -> None:
    queries = _queries(np.random.default_rng(SEED))
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/snapshot.db"
        _build(url)
        settings = Settings(database_url=url, build_on_start=False, default_hand=HANDS[0])
        answers: dict[str, Any] = {}
        with TestClient(create_app(settings)) as client:
            assert client.app.state.grasp.kernels_ready.wait(600), "kernels not ready"  # type: ignore[attr-defined]
            for hand in HANDS:
                for kind, route in (
                    ("sizes", "/grasp"),
                    ("boxes", "/grasp/box"),
                    ("optimal", "/grasp"),
                ):
                    got = []
                    for body in queries[kind]:
                        r = client.post(route, json={**body, "hand": hand})
                        got.append({"status": r.status_code, "body": r.json()})
                    answers[f"{hand}/{kind}"] = got
                    ok = sum(g["status"] == 200 for g in got)
                    print(f"{hand} {kind}: {ok}/{len(got)} answered", file=sys.stderr)
    out.write_text(json.dumps({"queries": queries, "answers": answers}))


def _diff(a: Any, b: Any, path: str, tol: float, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            out.append(f"{path}: keys {sorted(a.keys() ^ b.keys())}")
        for k in a.keys() & b.keys():
            _diff(a[k], b[k], f"{path}.{k}", tol, out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{path}: length {len(a)} != {len(b)}")
        for n, (x, y) in enumerate(zip(a, b, strict=False)):
            _diff(x, y, f"{path}[{n}]", tol, out)
    elif isinstance(a, float | int) and isinstance(b, float | int) and not isinstance(a, bool):
        if not (a == b or math.isclose(a, b, rel_tol=0, abs_tol=tol)):
            out.append(f"{path}: {a!r} != {b!r}")
    elif a != b:
        out.append(f"{path}: {a!r} != {b!r}")


def compare(a: Path, b: Path, tol: float) -> int:
    before, after = json.loads(a.read_text()), json.loads(b.read_text())
    diffs: list[str] = []
    _diff(before, after, "", tol, diffs)
    inexact: list[str] = []
    _diff(before, after, "", 0.0, inexact)
    n = sum(len(v) for v in before["answers"].values())
    for line in diffs[:40]:
        print(line)
    print(
        f"{n} answers compared, {len(diffs)} differences (tolerance {tol:g}), "
        f"{len(inexact)} values not identical to the last bit"
    )
    return 1 if diffs else 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("out", type=Path)
    cmp_ = sub.add_parser("compare")
    cmp_.add_argument("before", type=Path)
    cmp_.add_argument("after", type=Path)
    cmp_.add_argument("--tolerance", type=float, default=1e-12)
    args = parser.parse_args()
    if args.command == "record":
        record(args.out)
        return 0
    return compare(args.before, args.after, args.tolerance)


if __name__ == "__main__":
    raise SystemExit(main())
