"""Ranked grasps of a box (``service.core.box.grasps``) against one table answer, per grasp
type on the hand's shipped table sets, and optionally a figure of one box's ranked
candidates (its first type's). Run from the repository root::

    .venv/bin/python bench/bench_box.py [--hand allegro_right] [--boxes 200] [--plot F.png]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_record
from bench_box_types import shipped_tables

from service.api.wire import answer_json
from service.core.box.grasps import Box, BoxRefusal, Support, box_grasps
from service.core.grasp import table_grasp
from service.core.hand.roles import DEFAULT_ORDER
from service.core.kinematics.tree import collision_geometry
from service.core.table.grasp_table import GraspTable

EXAMPLE = Box(np.array([0.03, 0.1, 0.16]), np.eye(3), np.array([0.0, 0.0, 0.08]))
TABLE_TOP = Support(np.array([0.0, 0.0, 1.0]), 0.0)


def _box_edges(ax, box: Box, colour: str) -> None:  # type: ignore[no-untyped-def]
    half = box.size / 2
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * half
    world = corners @ box.rot.T + box.centre
    for a in range(8):
        for b in range(a + 1, 8):
            if np.sum(np.abs(corners[a] - corners[b]) > 1e-12) == 1:
                ax.plot(*world[[a, b]].T, color=colour, lw=0.8)


def plot(table: GraspTable, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    result = box_grasps(table, EXAMPLE, support=TABLE_TOP, max_candidates=4)
    assert not isinstance(result, BoxRefusal), result
    fig = plt.figure(figsize=(4 * len(result), 4.2))
    for n, c in enumerate(result, start=1):
        ax = fig.add_subplot(1, len(result), n, projection="3d")
        _box_edges(ax, EXAMPLE, "tab:cyan")
        a = c.answer
        wrist = Rotation.from_quat(a.wrist_orientation).as_matrix()
        geometry = collision_geometry(table.model, a.grasp, wrist, a.wrist_position)
        for centre, rot, half in zip(
            geometry.box_centre, geometry.box_rot, geometry.box_half, strict=True
        ):
            _box_edges(ax, Box(2 * half, rot, centre), "0.4")
        ax.scatter(*geometry.sphere_centre[:4].T, c=["red", "blue", "green", "orange"], s=30)
        ax.set_title(
            f"#{c.rank}: width along {c.width_axis}, from {c.approach_face}\n"
            f"depth {1000 * c.depth:.0f} mm, Q {a.q:.3f}",
            fontsize=9,
        )
        ax.set_box_aspect((1, 1, 1))
        lim = 0.2
        ax.set(xlim=(-lim, lim), ylim=(-lim, lim), zlim=(0, 2 * lim))
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_zticks([])
    fig.suptitle(
        "POST /grasp/box: a 30 × 100 × 160 mm box on a table (z = 0), ranked grasps", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    print(path)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", default="allegro_right")
    parser.add_argument("--boxes", type=int, default=200)
    parser.add_argument("--plot", help="write the ranked candidates of one box here")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tables = shipped_tables(args.hand, tmp)
    rng = np.random.default_rng(0)
    boxes = [
        Box(rng.uniform(0.02, 0.16, 3), Rotation.random(random_state=rng).as_matrix(), np.zeros(3))
        for _ in range(args.boxes)
    ]
    print(f"{args.hand}: the shipped sets of {', '.join(k for k in DEFAULT_ORDER if k in tables)}")
    kinds = [k for k in DEFAULT_ORDER if k in tables]
    for kind in kinds:
        table = tables[kind]
        box_grasps(table, boxes[0])  # compile and warm
        answer_json(table_grasp(table, 0.03, 0.05))
        # One table answer timed beside each box, so that both see the same machine (a shared
        # virtual machine's speed drifts within minutes): the ratio is the figure.
        for label, support in (("no support", None), ("a support plane", TABLE_TOP)):
            times, one, answered = [], [], 0
            for box in boxes:
                centre = np.array([0, 0, np.abs(box.rot[2]) @ box.size / 2])
                placed = Box(box.size, box.rot, centre)
                t0 = time.perf_counter()
                result = box_grasps(table, placed, support=support)
                times.append(time.perf_counter() - t0)
                answered += not isinstance(result, BoxRefusal)
                for _ in range(3):
                    t0 = time.perf_counter()
                    answer_json(table_grasp(table, 0.03, 0.05))
                    one.append(time.perf_counter() - t0)
            ratio = np.median(times) / np.median(one)
            print(
                f"{kind:>6}, {label}: box_grasps median {1e3 * np.median(times):.2f} ms, p99 "
                f"{1e3 * np.percentile(times, 99):.2f} ms; {answered}/{len(boxes)} boxes "
                f"graspable; one /grasp table answer of the same set with its JSON beside it: "
                f"median {1e6 * np.median(one):.1f} us; ratio {ratio:.1f}x"
            )
    if args.plot:
        plot(tables[kinds[0]], args.plot)


if __name__ == "__main__":
    perf_record.run("bench_box", main)
