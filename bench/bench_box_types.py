"""Which boxes on a table get a grasp, per grasp type and with every type, from the shipped
table sets; and whether the first grasp of each holds in the build's MuJoCo check.

Boxes: the household objects below (their published bounding boxes) and ``--boxes`` random
ones, each edge log-uniform in 15–250 mm, standing on a table (support plane z = 0) at a
random yaw. Each is asked of ``POST /grasp/box``'s core (``service.core.box.grasps``) with
each type's shipped set of the hand, then as the service answers it without a type (the types
in their default order). The first candidate's size (its depth and width) is then checked by
``offline.physics`` (the slab model of the build's check, six gravity directions, the hand's
execution defaults), and every type's first candidate is played in MuJoCo as a robot would
(``offline.lift``: the box on the table, the squeeze, a lift of the hand by 10 cm and a hold;
held: the box moved at most 2 cm and turned at most 15° in the hand). Run from the repository
root::

    .venv/bin/python bench/bench_box_types.py [--hand allegro_right] [--boxes 200]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import perf_record

from offline.lift import LiftParams, lift_check
from offline.physics import GraspInputs, check_grasp, static_plan
from service.api.wire import to_wire
from service.core.box.grasps import Box, BoxRefusal, Support, box_grasps
from service.core.grasp import Refusal, table_grasp
from service.core.hand.roles import DEFAULT_ORDER
from service.core.table.grasp_table import GraspTable
from service.shipped_tables import import_shipped_sets
from service.store import db, repository

HOUSEHOLD = {  # m, as they stand on a table: x, y, z (z up)
    "16 mm die": (0.016, 0.016, 0.016),
    "26 mm block": (0.026, 0.026, 0.026),
    "57 mm cube": (0.057, 0.057, 0.057),
    "foam brick": (0.05, 0.075, 0.05),
    "gelatin box": (0.028, 0.085, 0.073),
    "can's box": (0.05, 0.097, 0.082),
    "marker's box": (0.018, 0.018, 0.121),
    "bottle's box": (0.065, 0.098, 0.25),
    "cracker box": (0.06, 0.158, 0.21),
}
TABLE = Support(np.array([0.0, 0.0, 1.0]), 0.0)


def _boxes(n: int, seed: int) -> list[tuple[str, Box]]:
    rng = np.random.default_rng(seed)
    out = []
    for name, size in HOUSEHOLD.items():
        out.append((name, Box(np.array(size), np.eye(3), np.array([0.4, 0.0, size[2] / 2]))))
    for k in range(n):
        size = np.exp(rng.uniform(np.log(0.015), np.log(0.25), 3))
        rot = Rotation.from_euler("z", rng.uniform(0, np.pi)).as_matrix()
        out.append((f"random {k}", Box(size, rot, np.array([0.4, 0.0, size[2] / 2]))))
    return out


def shipped_tables(hand: str, scratch: str) -> dict[str, GraspTable]:
    url = f"sqlite:///{scratch}/bench.db"
    db.upgrade_to_head(url)
    engine = db.make_engine(url)
    factory = db.make_session_factory(engine)
    with factory.begin() as session:
        repository.sync_shipped_hands(session)
    import_shipped_sets(factory, [hand])
    tables = {}
    with factory() as session:
        for kind, version in repository.active_versions(session, hand).items():
            table_set = repository.get_table_set(session, version)
            regions = repository.load_regions(session, version)
            tables[kind] = GraspTable.from_store(table_set, regions)
    engine.dispose()  # the caller removes the scratch folder
    return tables


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", default="allegro_right")
    parser.add_argument("--boxes", type=int, default=200)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--mass", type=float, default=LiftParams().mass, help="kg, the lift's box")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        tables = shipped_tables(args.hand, scratch)
    kinds = [k for k in DEFAULT_ORDER if k in tables]
    missing = [k for k in DEFAULT_ORDER if k not in tables]
    print(f"{args.hand}: shipped sets of {', '.join(kinds)}" + (
        f" (none of {', '.join(missing)})" if missing else ""
    ))  # fmt: skip
    boxes = _boxes(args.boxes, args.seed)
    model = tables[kinds[0]].model
    plan = static_plan(model)
    answered = {k: 0 for k in kinds}
    first_of: dict[str, str] = {}
    held = {k: [0, 0] for k in kinds}
    lifted = {k: [0, 0] for k in kinds}  # each type's own first candidate
    lifted_first = [0, 0]  # the first answer in the default order
    lift = LiftParams(mass=args.mass)
    household, refused = [], []
    for name, box in boxes:
        found, lift_reason, why = {}, "", {}
        for kind in kinds:
            result = box_grasps(tables[kind], box, support=TABLE, max_candidates=1)
            if isinstance(result, BoxRefusal):
                why[kind] = result.message
            else:
                answered[kind] += 1
                found[kind] = result[0]
                check = lift_check(
                    tables[kind].model, to_wire(result[0].answer), box.size, box.rot, box.centre,
                    TABLE.normal, TABLE.offset, lift,
                )  # fmt: skip
                lifted[kind][0] += int(check.held)
                lifted[kind][1] += 1
                if len(found) == 1:
                    lifted_first[0] += int(check.held)
                    lifted_first[1] += 1
                    lift_reason = check.reason
        first = next((k for k in kinds if k in found), None)
        if first is None:
            refused.append(f"  {name:14s} " + "; ".join(f"{k}: {m}" for k, m in why.items()))
        if first is not None:
            first_of[name] = first
            c = found[first]
            answer = table_grasp(tables[first], c.depth, c.width)
            if not isinstance(answer, Refusal):
                check = check_grasp(model, GraspInputs.from_answer(answer), plan=plan)
                held[first][0] += int(check.held)
                held[first][1] += 1
        if name in HOUSEHOLD:
            verdict = "" if first is None else (
                ", lifted" if not lift_reason else f", not lifted: {lift_reason}"
            )  # fmt: skip
            household.append(f"  {name:14s} {' x '.join(f'{1000 * s:.0f}' for s in box.size)} mm: "
                             + (first or "refused") + verdict)  # fmt: skip
    n = len(boxes)
    print(f"{n} boxes on a table ({len(HOUSEHOLD)} household, {args.boxes} random, edges "
          "15-250 mm):")  # fmt: skip
    for kind in kinds:
        print(f"  {kind:7s} alone answers {answered[kind]:4d} ({100 * answered[kind] / n:.0f}%)")
    total = len(first_of)
    print(f"  every type, in the default order: {total} ({100 * total / n:.0f}%), first by type: "
          + ", ".join(f"{k} {sum(v == k for v in first_of.values())}" for k in kinds))  # fmt: skip
    for kind in kinds:
        ok, checked = held[kind]
        if checked:
            print(f"  {kind:7s} first grasps held in the six-direction check: {ok}/{checked} "
                  f"({100 * ok / checked:.1f}%)")  # fmt: skip
    for kind in kinds:
        ok, checked = lifted[kind]
        if checked:
            print(f"  {kind:7s} first candidates held in the lift ({1000 * lift.mass:.0f} g box): "
                  f"{ok}/{checked} ({100 * ok / checked:.1f}%)")  # fmt: skip
    ok, checked = lifted_first
    if checked:
        print(f"  the service's first answer (default order) held in the lift: {ok}/{checked} "
              f"({100 * ok / checked:.1f}%)")  # fmt: skip
    print("household objects, the type answering first:")
    print("\n".join(household))
    print(f"refused by every type ({len(refused)}), and why:")
    print("\n".join(refused))


if __name__ == "__main__":
    perf_record.run("bench_box_types", main)
