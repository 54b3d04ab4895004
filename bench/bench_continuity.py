"""Is the served grasp a continuous function of the size? Walk lines of constant height and of
constant width through each shipped table set of a hand in small steps, as a robot's jittering
size estimate would, and measure how far the wrist moves per step.

Lines: every ``--spacing`` of height from the grid's lowest, each walked across the grid's
widths, and every ``--spacing`` of width, each walked up the grid's heights, in ``--step``
steps. A step counts where the table answers both of its sizes (a valid configuration, refined
where the service refines). For each step: the wrist's move (the root link's origin in O), and
whether its sizes lie in different regions (a region seam). Reported per grasp type: the steps,
those across a seam, those moving the wrist by more than ``--jump``, how many of those lie on a
seam, those turning the wrist by more than 5°, the sizes the service had to refine, and the
largest moves with the wrist's turn and the largest joint change of each. Run from the repository
root::

    .venv/bin/python bench/bench_continuity.py [--hand allegro_right] [--step 0.0005]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_record
from bench_box_types import shipped_tables

from service.core.hand.roles import DEFAULT_ORDER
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


@dataclass
class Walk:
    steps: int = 0  # steps whose two sizes the table answers
    seams: int = 0  # of those, across a region seam
    jumps: int = 0  # moving the wrist by more than the jump
    jumps_on_seam: int = 0
    turns: int = 0  # turning the wrist by more than TURN
    sizes: int = 0  # sizes answered
    refined: int = 0  # of those, refined by the service
    largest: list[tuple[float, float, float, str, int, int]] = field(default_factory=list)


TURN = np.radians(5.0)


def walk(table: GraspTable, spacing: float, step: float, jump: float) -> Walk:
    out = Walk()
    for heights, widths in _lines(table, spacing, step):
        configs, refined = table_configurations(table, heights, widths, refine=True)
        rows = configs.rows
        valid = is_valid(rows[:, layout.STATUS], rows[:, layout.INLIM], rows[:, layout.HALLOW],
                         heights)  # fmt: skip
        region = table.region_of(heights, widths)
        out.sizes += int(valid.sum())
        out.refined += int((refined & valid).sum())
        both = valid[:-1] & valid[1:]
        move = np.linalg.norm(np.diff(configs.wrist_position, axis=0), axis=1)
        rot = configs.wrist_rotation
        relative = np.einsum("nji,njk->nik", rot[:-1], rot[1:])  # R_k^T R_k+1
        cos = (np.trace(relative, axis1=1, axis2=2) - 1.0) / 2.0
        turn = np.arccos(np.clip(np.nan_to_num(cos, nan=1.0), -1.0, 1.0))
        joints = np.abs(np.diff(configs.joints, axis=0)).max(axis=1)
        seam = region[:-1] != region[1:]
        out.steps += int(both.sum())
        out.seams += int((both & seam).sum())
        out.turns += int((both & (turn > TURN)).sum())
        large = both & (move > jump)
        out.jumps += int(large.sum())
        out.jumps_on_seam += int((large & seam).sum())
        for k in np.flatnonzero(large):
            sizes = (f"{1000 * heights[k]:.1f} x {1000 * widths[k]:.1f} -> "
                     f"{1000 * heights[k + 1]:.1f} x {1000 * widths[k + 1]:.1f}")  # fmt: skip
            out.largest.append((float(move[k]), float(np.degrees(turn[k])), float(joints[k]),
                                sizes, int(region[k]), int(region[k + 1])))  # fmt: skip
    out.largest = sorted(out.largest, reverse=True)[:5]
    return out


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
    for kind in [k for k in DEFAULT_ORDER if k in tables]:
        table = tables[kind]
        r = walk(table, args.spacing, args.step, args.jump)
        print(
            f"{kind:>6} ({len(table.regions)} regions): {r.steps} steps, {r.seams} across a "
            f"region seam, {r.jumps} jumps ({100 * r.jumps / max(r.steps, 1):.2f}%), "
            f"{r.jumps_on_seam} of them on a seam; {r.turns} steps turn the wrist by more than "
            f"{np.degrees(TURN):.0f} deg; {r.refined} of {r.sizes} sizes refined"
        )
        for move, turn, joint, sizes, ra, rb in r.largest:
            print(f"         {1000 * move:5.1f} mm, {turn:5.1f} deg, joints up to {joint:.2f} rad:"
                  f" {sizes} mm (h x w), regions {ra} -> {rb}")  # fmt: skip


if __name__ == "__main__":
    perf_record.run("bench_continuity", main)
