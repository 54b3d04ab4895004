"""Cost of an answer's postures (pregrasp, squeeze, approach): one answer and a batch.

Rows are valid configurations near the optima of a few sizes (steps ii-vii at perturbed
reference points), so no table build is needed. Run from the repository root::

    .venv/bin/python bench/bench_postures.py [--hand allegro_right] [--n 100000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import perf_record

from service.core.hand.model import load_hand
from service.core.postures.compute import grasp_postures, many_postures
from service.core.search.optimal import optimal_configurations
from service.core.solve.configurations import solve_configurations

SIZES = [(0.03, 0.05), (0.01, 0.04), (0.04, 0.06), (0.02, 0.07), (0.05, 0.035), (0.01, 0.08)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hand", default="allegro_right")
    parser.add_argument("--n", type=int, default=100_000, help="batch size")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    model = load_hand(args.hand)
    h0 = np.array([s[0] for s in SIZES])
    w0 = np.array([s[1] for s in SIZES])
    seeds = optimal_configurations(model, h0, w0).configurations
    rng = np.random.default_rng(0)
    pick = rng.choice(np.flatnonzero(seeds.valid), 4 * args.n)
    refs = seeds.reference_points[pick] + rng.normal(0, 0.001, (pick.size, 3))
    configs = solve_configurations(model, seeds.heights[pick], seeds.widths[pick], refs)
    keep = np.flatnonzero(configs.valid)[: args.n]
    rows, h, w = configs.rows[keep], configs.heights[keep], configs.widths[keep]
    print(f"{args.hand}: {keep.size} valid rows near {len(SIZES)} optima")
    execution = model.execution
    many_postures(model, rows[:2], h[:2], w[:2], execution)  # compile / load the cache

    times = []
    for k in range(min(5000, keep.size)):
        row = rows[k].tolist()  # as service.core.grasp holds it
        t0 = time.perf_counter()
        grasp_postures(model, row, float(h[k]), float(w[k]), execution)
        times.append(time.perf_counter() - t0)
    print(
        f"one answer (grasp_postures, from a list row): median {np.median(times) * 1e6:.1f} us,"
        f" p99 {np.percentile(times, 99) * 1e6:.1f} us"
    )
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        batch = many_postures(model, rows, h, w, execution)
        best = min(best, time.perf_counter() - t0)
    print(
        f"batch of {keep.size}: {best / keep.size * 1e6:.2f} us per answer (best of 3, one core);"
        f" clearance short of {execution.clearance} m in {np.mean(batch.clearance < execution.clearance - 1e-9):.2%},"  # noqa: E501
        f" squeeze clamped in {np.mean(batch.squeeze_clamped):.1%}"
    )


if __name__ == "__main__":
    perf_record.run("bench_postures", main)
