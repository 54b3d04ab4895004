"""Build cost against grid size: the paper's 1 mm grid (40,000 samples) and two coarser ones.

.venv/bin/python bench/bench_build.py
"""

from __future__ import annotations

import os
import tempfile
import time

import perf_record

from offline.build import BuildParams, run_build
from offline.grid import GridSpec


def main() -> None:
    for step in (0.004, 0.002, 0.001):
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, "grasp.db")
            grid = GridSpec.with_resolution(step)
            t0 = time.perf_counter()
            _version, summary = run_build(BuildParams(grid=grid), f"sqlite:///{path}")
            wall = time.perf_counter() - t0
            size = sum(os.path.getsize(os.path.join(tmp, f)) for f in os.listdir(tmp))
            s = summary["stats"]
            n = grid.shape[0] * grid.shape[1]
            print(
                f"step {step * 1000:.0f} mm: {n} samples, {wall:.1f} s end to end "
                f"({wall / n * 1e6:.0f} us/sample), feasible {s['q_ratio_grid']['n']}, "
                f"regions {s['n_regions']}, max fit error {s['max_fit_error'] * 1000:.3f} mm, "
                f"Q ratio grid median {s['q_ratio_grid']['median']:.4f} "
                f"p5 {s['q_ratio_grid']['p5']:.4f}; off grid {s['q_ratio_off_grid']}, "
                f"store {size / 1e6:.1f} MB, timings {summary['timings']}"
            )


if __name__ == "__main__":
    perf_record.run("bench_build", main)
