"""Is the served grasp a continuous function of the size? Walk lines of constant height and of
constant width through each shipped table set of a hand in small steps, as a robot's jittering
size estimate would, and measure how far the wrist moves per step.

Lines: every ``--spacing`` of height from the grid's lowest, each walked across the grid's
widths, and every ``--spacing`` of width, each walked up the grid's heights, in ``--step``
steps. A step counts where the table answers both of its sizes (a valid configuration, refined
where the service refines). For each step: the wrist's move (the root link's origin in O), and
whether its sizes lie in different regions (a region seam). Reported per grasp type: the steps,
those across a seam, those moving the wrist by more than ``--jump``, how many of those lie on a
seam, the sizes the service had to refine, and the largest moves. Run from the repository
root::

    .venv/bin/python bench/bench_continuity.py [--hand allegro_right] [--step 0.0005]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_record
from bench_box_types import shipped_tables

from service.core.solve import layout
from service.core.solve.ik import is_valid
from service.core.table.grasp_table import GraspTable, table_configurations


def _lines(table: GraspTable, spacing: float, step: float) -> list[tuple[np.ndarray, np.ndarray]]:
    h0, h1, _ = (float(v) for v in table.grid["height"])
    w0, w1, _ = (float(v) for v in table.grid["width"])
    out = []
    walk_w = np.arange(w0, w1 + 1e-12, step)
    walk_h = np.arange(h0, h1 + 1e-12, step)
    for h in np.arange(h0, h1 + 1e-12, spacing):
        out.append((np.full(walk_w.size, h), walk_w))
    for w in np.arange(w0, w1 + 1e-12, spacing):
        out.append((walk_h, np.full(walk_h.size, w)))
    return out


def walk(table: GraspTable, spacing: float, step: float, jump: float) -> dict[str, object]:
    steps = seams = big = big_on_seam = sizes = refined_sizes = 0
    moves: list[tuple[float, float, float, float, float, int, int]] = []
    for heights, widths in _lines(table, spacing, step):
        configs, refined = table_configurations(table, heights, widths, refine=True)
        rows = configs.rows
        valid = is_valid(rows[:, layout.STATUS], rows[:, layout.INLIM], rows[:, layout.HALLOW],
                         heights)  # fmt: skip
        region = table.region_of(heights, widths)
        sizes += int(valid.sum())
        refined_sizes += int((refined & valid).sum())
        both = valid[:-1] & valid[1:]
        move = np.linalg.norm(np.diff(configs.wrist_position, axis=0), axis=1)
        seam = region[:-1] != region[1:]
        steps += int(both.sum())
        seams += int((both & seam).sum())
        large = both & (move > jump)
        big += int(large.sum())
        big_on_seam += int((large & seam).sum())
        for k in np.flatnonzero(large):
            moves.append((float(move[k]), heights[k], widths[k], heights[k + 1], widths[k + 1],
                          int(region[k]), int(region[k + 1])))  # fmt: skip
    moves.sort(reverse=True)
    return {
        "steps": steps,
        "seams": seams,
        "big": big,
        "big_on_seam": big_on_seam,
        "sizes": sizes,
        "refined": refined_sizes,
        "largest": moves[:5],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", default="allegro_right")
    parser.add_argument("--step", type=float, default=0.0005, help="m between sizes on a line")
    parser.add_argument("--spacing", type=float, default=0.01, help="m between lines")
    parser.add_argument("--jump", type=float, default=0.002, help="m: a wrist move above is a jump")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        tables = shipped_tables(args.hand, scratch)
    print(f"{args.hand}: lines every {1000 * args.spacing:g} mm of height and of width, walked "
          f"in {1000 * args.step:g} mm steps; a jump moves the wrist by more than "
          f"{1000 * args.jump:g} mm")  # fmt: skip
    for kind, table in tables.items():
        r = walk(table, args.spacing, args.step, args.jump)
        steps = int(r["steps"])  # type: ignore[call-overload]
        share = 100 * int(r["big"]) / max(steps, 1)  # type: ignore[call-overload]
        print(
            f"{kind:>6} ({len(table.regions)} regions): {steps} steps, {r['seams']} across a "
            f"region seam, {r['big']} jumps ({share:.2f}%), {r['big_on_seam']} of them on a "
            f"seam; {r['refined']} of {r['sizes']} sizes refined"
        )
        for move, ha, wa, hb, wb, ra, rb in r["largest"]:  # type: ignore[attr-defined]
            sizes = f"{1000 * ha:.1f} x {1000 * wa:.1f} -> {1000 * hb:.1f} x {1000 * wb:.1f}"
            print(f"         {1000 * move:5.1f} mm: {sizes} mm (h x w), regions {ra} -> {rb}")


if __name__ == "__main__":
    perf_record.run("bench_continuity", main)
