"""Core speed: configurations per second (batch of 100,000), one configuration, one search.

.venv/bin/python bench/bench_core.py
"""

from __future__ import annotations

import time

import numpy as np
import perf_record

from service.core.hand.canonical import arrays_for
from service.core.search.optimal import optimal_configurations
from service.core.solve.configurations import solve_configurations
from service.core.table.grasp_table import GraspTable, table_configuration, table_configurations


def main() -> None:
    arrays = arrays_for("allegro_right")
    rng = np.random.default_rng(0)
    seeds = optimal_configurations(arrays, [0.03, 0.05, 0.02], [0.05, 0.04, 0.07]).configurations
    n = 100_000
    pick = rng.integers(0, 3, n)
    h = seeds.heights[pick]
    w = seeds.widths[pick]
    refs = seeds.reference_points[pick] + rng.normal(0, 0.002, (n, 3))
    solve_configurations(arrays, h[:10], w[:10], refs[:10])  # compile / load the cache
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        solve_configurations(arrays, h, w, refs)
        best = min(best, time.perf_counter() - t0)
    print(f"batch of {n}: {n / best:,.0f} configurations/s (best of 3, one core)")
    times = []
    for k in range(2000):
        t0 = time.perf_counter()
        solve_configurations(arrays, h[k : k + 1], w[k : k + 1], refs[k : k + 1])
        times.append(time.perf_counter() - t0)
    print(
        f"one configuration: median {np.median(times) * 1e6:.1f} us, p99 "
        f"{np.percentile(times, 99) * 1e6:.1f} us (solve_configurations, n=1)"
    )
    times = []
    for k in range(50):
        t0 = time.perf_counter()
        optimal_configurations(arrays, [h[k]], [w[k]])
        times.append(time.perf_counter() - t0)
    print(f"one optimal search (steps i+viii): median {np.median(times) * 1e3:.2f} ms")
    ratio = np.median(times) / (best / n)
    print(f"optimal search / one batch configuration: {ratio:,.0f}x")
    table_path(np.median(times))


def table_path(optimal_s: float) -> None:
    """The online path end to end in process: region lookup, surfaces, steps (ii)-(vii)."""
    import tempfile

    from offline.build import BuildParams, run_build
    from service.store import db, repository

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{tmp}/grasp.db"
        version, _ = run_build(BuildParams(physics_samples=0), url)  # the 1 mm grid; no MuJoCo
        factory = db.make_session_factory(db.make_engine(url))
        with factory.begin() as s:
            table = GraspTable.from_store(
                repository.get_table_set(s, version), repository.load_regions(s, version)
            )
    rng = np.random.default_rng(1)
    h = rng.uniform(0.001, 0.2, 200_000)
    w = rng.uniform(0.001, 0.2, 200_000)
    keep = table.feasible(h, w)
    h, w = h[keep][:20000], w[keep][:20000]
    table_configurations(table, h[:2], w[:2])
    times = []
    for k in range(5000):
        hk, wk = float(h[k]), float(w[k])
        t0 = time.perf_counter()
        table_configuration(table, hk, wk)
        times.append(time.perf_counter() - t0)
    med = float(np.median(times))
    print(
        f"one object by the table (lookup + surfaces + steps ii-vii, refinement when needed):"
        f" median {med * 1e6:.1f} us, mean {np.mean(times) * 1e6:.1f} us,"
        f" p99 {np.percentile(times, 99) * 1e6:.1f} us;"
        f" optimal search / table = {optimal_s / med:,.0f}x"
    )
    t0 = time.perf_counter()
    configs, refined = table_configurations(table, h, w)
    dt = time.perf_counter() - t0
    print(
        f"batch of {h.size} feasible off-grid objects by the table: {h.size / dt:,.0f} grasps/s,"
        f" {configs.valid.mean():.2%} valid, {refined.mean():.1%} refined"
    )
    t0 = time.perf_counter()
    configs, _ = table_configurations(table, h, w, refine=False)
    dt = time.perf_counter() - t0
    print(
        f"same batch without refinement: {h.size / dt:,.0f} grasps/s,"
        f" {configs.valid.mean():.2%} valid"
    )


if __name__ == "__main__":
    perf_record.run("bench_core", main)
