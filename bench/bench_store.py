"""Benchmark of the table store: the paper's full grid (40,000 samples) in and out of SQLite.

Why a script and not a test: timings depend on the machine; the figures go into
docs/performance.md (``--no-record``: printed only). Run from the repository root::

    .venv/bin/python bench/bench_store.py [--side 200] [--repeat 3] [--url sqlite:///...]

Without ``--url`` a fresh SQLite file in a temporary directory is used (migrated first).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import perf_record
from sqlalchemy.orm import Session, sessionmaker

from service.store import db, repository

HAND = "bench_hand"


def grid_columns(side: int, rng: np.random.Generator) -> dict[str, Any]:
    """Sample columns of a ``side`` × ``side`` grid, 1..side mm, shaped like a real build's."""
    sizes = np.arange(1, side + 1) * 1e-3
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    n = side * side
    feasible = rng.random(n) > 0.2
    return {
        "i": i.ravel(),
        "j": j.ravel(),
        "height": sizes[i.ravel()],
        "width": sizes[j.ravel()],
        "feasible": feasible,
        "status": np.where(feasible, 0, 3),
        "region": np.where(feasible, rng.integers(0, 6, n), -1).astype(float),
        "ref_x": rng.normal(size=n),
        "ref_y": rng.normal(size=n),
        "ref_z": rng.normal(size=n),
        "q": rng.random(n),
        "q_hand": rng.random(n),
        "q_fingertips": rng.random(n),
        "q_height": rng.random(n),
        "allowed_height": rng.random(n),
        "joints": rng.normal(size=(n, 16)),
        "q_table": rng.random(n),
        "table_valid": feasible,
    }


def timed(run: Callable[[], object]) -> float:
    start = time.perf_counter()
    run()
    return time.perf_counter() - start


def one_build(
    factory: sessionmaker[Session], columns: dict[str, Any], side: int
) -> dict[str, float]:
    sizes = (np.arange(1, side + 1) * 1e-3).tolist()
    with factory.begin() as session:
        version = repository.create_table_set(session, HAND, {"bench": True}, sizes, sizes)
    with factory.begin() as session:
        insert = timed(lambda: repository.insert_samples(session, version, columns))
        start = time.perf_counter()
    commit = time.perf_counter() - start
    with factory.begin() as session:
        repository.finish_table_set(session, version, {}, {}, None, None)
        repository.activate(session, HAND, version)
    with factory() as session:
        load_all = timed(lambda: repository.load_sample_columns(session, version))
        page = timed(lambda: repository.load_samples(session, version, offset=20_000, limit=1000))
    return {"insert": insert, "commit": commit, "load_columns": load_all, "page_1000": page}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--side", type=int, default=200, help="grid points per axis")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--url", default=None)
    parser.add_argument(perf_record.NO_RECORD, action="store_true", help=perf_record.NO_RECORD_HELP)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        url = args.url or f"sqlite:///{Path(tmp) / 'bench.db'}"
        db.upgrade_to_head(url)
        engine = db.make_engine(url)
        factory = db.make_session_factory(engine)
        with factory.begin() as session:
            repository.upsert_hand(session, HAND, "{}")
        columns = grid_columns(args.side, np.random.default_rng(0))
        runs = [one_build(factory, columns, args.side) for _ in range(args.repeat)]
        engine.dispose()
        size = sum(p.stat().st_size for p in Path(tmp).glob("bench.db*"))
    n = args.side**2
    print(f"{n} samples per build, {args.repeat} builds, median of runs:")
    for key in runs[0]:
        print(f"  {key:>12}: {statistics.median(r[key] for r in runs):.3f} s")
    print(f"  insert rate: {n / statistics.median(r['insert'] for r in runs):,.0f} rows/s")
    if args.url is None:
        print(f"  store size: {size / 1e6:.1f} MB for {args.repeat} sets")


if __name__ == "__main__":
    perf_record.run("bench_store", main)
