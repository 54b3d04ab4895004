"""Do the service's grasps hold a box in MuJoCo? The physics check over many sizes of a hand.

For random feasible sizes: the service's configuration (``--source optimal``: the full search,
as ``method="optimal"`` answers; ``--source table``: a table set built here at
``--resolution``, as ``method="table"`` answers, with their regions) and its own postures
(``service.core.postures.compute``, the hand's execution defaults unless ``--force`` or
``--stiffness``),
checked by ``offline.physics`` in all six gravity directions. Prints the held fraction per
direction and overall (per region for a table), every failure with its reason, and the cost
per grasp. Run from the repository root::

    .venv/bin/python bench/bench_physics.py --hand allegro_right --sizes 60
    .venv/bin/python bench/bench_physics.py --hand leap_right --source table --resolution 0.005
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import perf_record

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from offline.physics import DIRECTIONS, GraspInputs, GraspPhysics, PhysicsParams, check_grasps
from service.core.grasp import Refusal, optimal_grasp, table_grasps
from service.core.hand.model import Execution, HandModel, load_hand
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import GraspTable

SIZE_BOX = ((0.002, 0.1), (0.002, 0.16))  # m: heights, widths sampled (every hand's reach)


def optimal_inputs(model: HandModel, n: int, seed: int, execution: Execution) -> list[GraspInputs]:
    """The service's ``method="optimal"`` answers at ``n`` random sizes where it gives one
    (rejection sampling in :data:`SIZE_BOX`), with their own postures."""
    rng = np.random.default_rng(seed)
    (h0, h1), (w0, w1) = SIZE_BOX
    out: list[GraspInputs] = []
    while len(out) < n:
        h, w = float(rng.uniform(h0, h1)), float(rng.uniform(w0, w1))
        answer = optimal_grasp(model, None, h, w, QualityParams(), execution=execution)
        if not isinstance(answer, Refusal):
            out.append(GraspInputs.from_answer(answer))
    return out


def table_inputs(table: GraspTable, n: int, seed: int, execution: Execution) -> list[GraspInputs]:
    """The service's ``method="table"`` answers at ``n`` random feasible sizes of the table
    (those it refuses are said and skipped), with their regions and own postures."""
    rng = np.random.default_rng(seed)
    (h0, h1, _), (w0, w1, _) = table.grid["height"], table.grid["width"]
    h_list: list[float] = []
    w_list: list[float] = []
    while len(h_list) < n:
        h, w = rng.uniform(h0, h1, 4096), rng.uniform(w0, w1, 4096)
        keep = table.feasible(h, w)
        h_list += h[keep].tolist()
        w_list += w[keep].tolist()
    answers = list(table_grasps(table, h_list[:n], w_list[:n], executions=[execution] * n))
    out = []
    for answer in answers:
        if isinstance(answer, Refusal):
            print(f"  refused: {answer.message}")
        else:
            out.append(GraspInputs.from_answer(answer))
    return out


def build_table(hand: str, resolution: float, folder: str) -> GraspTable:
    """A table set of ``hand`` on a ``resolution`` grid, built (without its own physics
    stage) into a temporary SQLite store."""
    from offline.build import BuildParams, run_build
    from offline.grid import GridSpec
    from service.store import db, repository

    url = f"sqlite:///{Path(folder) / 'bench.db'}"
    # the build's own MuJoCo stage off: this bench checks its own sample of sizes
    params = BuildParams(hand=hand, grid=GridSpec.with_resolution(resolution), physics_samples=0)
    version, summary = run_build(params, url)
    print(f"table set {version} of {hand}: {summary['stats']['n_regions']} regions, built in "
          f"{summary['timings']['total_s']:.1f} s")  # fmt: skip
    with db.make_session_factory(db.make_engine(url))() as session:
        table_set = repository.get_table_set(session, version)
        return GraspTable.from_store(table_set, repository.load_regions(session, version))


def _fractions(results: Sequence[GraspPhysics]) -> str:
    n = len(results)
    held = sum(r.held for r in results)
    per = "  ".join(
        f"{d} {100 * sum(r.directions[d].held for r in results) / n:5.1f}%" for d in DIRECTIONS
    )
    static = sum(r.static_ok for r in results)
    return f"held {held}/{n} = {100 * held / n:5.1f}%  static ok {static}/{n}  |  {per}"


def report(
    name: str,
    inputs: Sequence[GraspInputs],
    results: Sequence[GraspPhysics],
    wall: float,
    workers: int,
    every_region: bool,
) -> None:
    print(f"\n{name}: {_fractions(results)}")
    regions = sorted({r.region for r in results if r.region is not None})
    for region in regions:
        part = [r for r in results if r.region == region]
        if every_region or not all(r.ok for r in part):
            print(f"  region {region:4d}: {_fractions(part)}")
    if regions:
        full = sum(all(r.ok for r in results if r.region == g) for g in regions)
        print(f"  regions with every sampled grasp ok: {full}/{len(regions)}")
    for r in results:
        if not r.ok:
            worst = max(r.directions.values(), key=lambda d: d.displacement)
            print(
                f"  FAIL h {1000 * r.height:5.1f} mm w {1000 * r.width:5.1f} mm region "
                f"{r.region}: {r.reason} (worst {1000 * worst.displacement:.1f} mm, "
                f"{worst.rotation_deg:.1f}°; squeeze moved it {1000 * r.squeeze_shift:.1f} mm; "
                f"touching {','.join(r.tips_in_contact)})"
            )
    cost = sum(r.seconds for r in results) / len(results)
    held = [d for r in results if r.held for d in r.directions.values()]
    disp = max((d.displacement for d in held), default=float("nan"))
    turn = max((d.rotation_deg for d in held), default=float("nan"))
    torque = max(
        max(abs(s - g) for s, g in zip(i.squeeze, i.grasp, strict=True)) * i.stiffness
        for i in inputs
    )
    print(
        f"  cost {cost:.3f} s of one core per grasp; {wall:.1f} s wall for {len(results)} "
        f"grasps on {workers} worker(s); a held box moved ≤ {1000 * disp:.1f} mm, turned "
        f"≤ {turn:.1f}°; largest squeeze torque {torque:.2f} N·m"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", action="append", help="repeatable; default: all shipped")
    parser.add_argument("--sizes", type=int, default=40, help="random feasible sizes per hand")
    parser.add_argument("--source", choices=("optimal", "table"), default="optimal")
    parser.add_argument("--resolution", type=float, default=0.005, help="table grid step, m")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--every-region", action="store_true", help="a line per region")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--force", type=float, help="N per finger (default: the hand's)")
    parser.add_argument("--stiffness", type=float, help="N·m/rad (default: the hand's)")
    parser.add_argument("--friction", type=float, default=PhysicsParams.friction)
    parser.add_argument("--mass", type=float, default=PhysicsParams.mass)
    parser.add_argument("--below", type=float, help="m under the grasp plane (default: h)")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    params = PhysicsParams(friction=args.friction, mass=args.mass, below=args.below)
    hands = args.hand or ["allegro_right", "allegro_left", "leap_right"]
    print(f"physics {params.as_dict()}")
    for name in hands:
        model = load_hand(name)
        execution = dataclasses.replace(
            model.execution,
            **{
                k: v
                for k, v in (("force", args.force), ("stiffness", args.stiffness))
                if v is not None
            },
        )
        if args.source == "table":
            with tempfile.TemporaryDirectory() as folder:
                table = build_table(name, args.resolution, folder)
            inputs = table_inputs(table, args.sizes, args.seed, execution)
        else:
            inputs = optimal_inputs(model, args.sizes, args.seed, execution)
        start = time.perf_counter()
        results = check_grasps(model, inputs, params, workers=args.workers)
        wall = time.perf_counter() - start
        title = (
            f"{name} ({args.source}, force {execution.force} N, "
            f"stiffness {execution.stiffness} N·m/rad)"
        )
        report(title, inputs, results, wall, args.workers, args.every_region)


if __name__ == "__main__":
    perf_record.run("bench_physics", main)
