"""The build's physics stage: which grasps of a new table set are checked in MuJoCo, and the
summary stored with the set, quoted by every answer for its region and gated on before
publishing.

Which: the feasible grid samples of every region, taken in turns (one per region per turn,
each region's in a fixed pseudo-random order) up to the budget, but at least one per region,
so that every answer can quote its region's checks; coarse grids are checked entirely.
What is checked is what the service answers at that size (the table path, its own squeeze),
not the sweep's optimum.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict
from typing import Any

import numpy as np

from offline.grid import GridSpec
from offline.physics import GraspInputs, PhysicsParams, check_grasps
from service.core.grasp import Refusal, table_grasps
from service.core.table.grasp_table import GraspTable

DIRECTIONS = ("+x", "-x", "+y", "-y", "+z", "-z")  # gravity along these axes of O
MAX_FAILURES_LISTED = 20


def pick_samples(
    region_of: np.ndarray, feasible: np.ndarray, budget: int, seed: int = 0
) -> list[tuple[int, int]]:
    """Grid indices (i, j) to check: feasible samples spread over every region, ``budget`` of
    them but at least one per region (every one where the budget covers them all)."""
    rng = np.random.default_rng(seed)
    ok = feasible & (region_of >= 0)
    order: dict[int, list[tuple[int, int]]] = {}
    for i, j in zip(*np.nonzero(ok), strict=True):
        order.setdefault(int(region_of[i, j]), []).append((int(i), int(j)))
    queues = []
    for region in sorted(order):
        cells = order[region]
        queues.append([cells[k] for k in rng.permutation(len(cells))])
    picked: list[tuple[int, int]] = []
    budget = max(budget, len(queues))
    turn = 0
    while len(picked) < budget and any(turn < len(q) for q in queues):
        for q in queues:
            if turn < len(q) and len(picked) < budget:
                picked.append(q[turn])
        turn += 1
    return sorted(picked)


def _fractions(checks: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(checks)
    held = sum(bool(c["held"]) for c in checks)
    ok = sum(bool(c["held"]) and bool(c["static_ok"]) for c in checks)
    return {
        "n": n,
        "held": held,
        "held_fraction": held / n if n else 0.0,
        "ok": ok,  # held and passed the static checks: what the publish gate counts
        "ok_fraction": ok / n if n else 0.0,
        "directions": {
            d: (sum(bool(c["directions"][d]["held"]) for c in checks) / n if n else 0.0)
            for d in DIRECTIONS
        },
    }


def summarise(
    checks: Sequence[dict[str, Any]],
    params: dict[str, Any],
    execution: dict[str, float],
    seconds: float,
) -> dict[str, Any]:
    """The set's physics summary (``table_sets.physics``): overall, per direction, per region,
    the first failures with their reasons, the parameters, the execution the answers were
    made with (their squeeze's force and stiffness) and the time it took."""
    by_region: dict[int, list[dict[str, Any]]] = {}
    for c in checks:
        if c["region"] is not None:
            by_region.setdefault(int(c["region"]), []).append(c)
    failures = [
        {k: c[k] for k in ("height", "width", "region", "reason")} for c in checks if not c["held"]
    ]
    return {
        **_fractions(checks),
        "static_ok_fraction": (
            sum(bool(c["static_ok"]) for c in checks) / len(checks) if checks else 0.0
        ),
        "regions": {str(r): _fractions(cs) for r, cs in sorted(by_region.items())},
        "n_regions_checked": len(by_region),
        "failures": failures[:MAX_FAILURES_LISTED],
        "n_failures": len(failures),
        "params": params,
        "execution": execution,
        "seconds": seconds,
    }


def check_table_physics(
    table: GraspTable,
    feasible: np.ndarray,
    region_of: np.ndarray,
    grid: GridSpec,
    params: PhysicsParams,
    budget: int,
    *,
    workers: int | None = None,
    progress: Callable[[float], None] | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any] | None]:
    """Check the table's own answers at up to ``budget`` grid samples in MuJoCo: the rows for
    ``physics_checks`` and the set's summary (None when the budget is 0)."""
    if budget <= 0:
        return [], None
    t0 = time.perf_counter()
    picked = pick_samples(region_of, feasible, budget)
    heights, widths = grid.heights, grid.widths
    h = [float(heights[i]) for i, _ in picked]
    w = [float(widths[j]) for _, j in picked]
    answers = list(table_grasps(table, h, w))
    rows: list[dict[str, Any] | None] = [None] * len(picked)
    inputs: list[GraspInputs] = []
    where: list[int] = []
    for k, ((i, j), answer) in enumerate(zip(picked, answers, strict=True)):
        region = int(region_of[i, j])
        if isinstance(answer, Refusal):  # the table gives no grasp here: not held, say why
            rows[k] = {
                "i": i, "j": j, "height": h[k], "width": w[k], "region": region,
                "held": False, "static_ok": False, "penetration": None,
                "directions": {d: {"held": False} for d in DIRECTIONS},
                "reason": f"no table answer: {answer.message}",
            }  # fmt: skip
            continue
        inputs.append(GraspInputs.from_answer(answer, region=region))
        where.append(k)
    results = check_grasps(table.model, inputs, params, workers=workers, progress=progress)
    for k, result in zip(where, results, strict=True):
        i, j = picked[k]
        rows[k] = {"i": i, "j": j, **result.store_row()}
    checks = [r for r in rows if r is not None]
    execution = asdict(table.model.execution)
    return checks, summarise(checks, params.as_dict(), execution, time.perf_counter() - t0)
