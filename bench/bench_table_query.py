"""The table path of one query, piece by piece, on the default build.

For random in-grid sizes of the paper's 1 mm table: the compiled lookup (region, surfaces,
steps ii-vii), how many sizes need the short climb and how long it takes from Python, how many
then need the full search and how long that takes; and a request's one compiled call
(``GraspTable.answer_one``: the row, the climb where needed, the postures) for sizes answered
by the table's row and by the climb. Run from the repository root::

    .venv/bin/python bench/bench_table_query.py [--sizes 2000]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import perf_record
from bench_http import build_table

from service.core.answer import row_valid
from service.core.table.grasp_table import climb_configuration, search_configuration
from service.core.table.lookup import NO_FITTED_REGION


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, default=2000, help="in-region sizes to try")
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    from service.core.table.grasp_table import GraspTable
    from service.store import db, repository

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        version = build_table(url, 0.001)
        with db.make_session_factory(db.make_engine(url))() as session:
            table_set = repository.get_table_set(session, version)
            table = GraspTable.from_store(table_set, repository.load_regions(session, version))
    rng = np.random.default_rng(0)
    table.solve_one(0.05, 0.06)  # compiled or loaded before timing
    execution = table.model.execution
    table.answer_one(0.05, 0.06, execution)
    solve, climb, search = [], [], []
    request: dict[bool, list[float]] = {False: [], True: []}
    climbed = searched = tried = 0
    while tried < args.sizes:
        h, w = float(rng.uniform(0.001, 0.2)), float(rng.uniform(0.001, 0.2))
        start = time.perf_counter()
        region, row = table.solve_one(h, w)
        solve.append(time.perf_counter() - start)
        if region <= NO_FITTED_REGION:  # outside the grid, the domain or every region
            continue
        tried += 1
        start = time.perf_counter()
        found = table.answer_one(h, w, execution)
        if found.answer is not None:
            request[found.climbed].append(time.perf_counter() - start)
        if row_valid(row.tolist(), h):
            continue
        climbed += 1
        start = time.perf_counter()
        better = climb_configuration(table, h, w, row)
        climb.append(time.perf_counter() - start)
        if row_valid(better.tolist(), h):
            continue
        searched += 1
        start = time.perf_counter()
        search_configuration(table, h, w, row)
        search.append(time.perf_counter() - start)

    def ms(xs: list[float]) -> str:
        if not xs:
            return "none"
        return f"median {np.median(xs) * 1e3:.3f} ms, max {np.max(xs) * 1e3:.3f} ms"

    print(f"{tried} random sizes inside a region of table set {version} (1 mm grid):")
    print(f"  compiled lookup (all sizes): median {np.median(solve) * 1e6:.1f} us")
    print(f"  short climb: {climbed} sizes ({climbed / tried:.1%}), {ms(climb)}")
    print(f"  full search after it: {searched} sizes ({searched / tried:.2%}), {ms(search)}")
    print("  a request's one compiled call with postures (GraspTable.answer_one):")
    print(f"    the table's row valid: median {np.median(request[False]) * 1e6:.1f} us")
    print(f"    climbed: {ms(request[True])}")


if __name__ == "__main__":
    perf_record.run("bench_table_query", main)
