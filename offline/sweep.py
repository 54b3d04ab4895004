"""Step 1 of the paper: the optimal configuration at every grid sample, in parallel.

Each width column is one task: heights ascend, the first is searched from step (i) with the
probe lattice, and each next height starts from the previous optimum (warm start), so the
optimum follows one continuous branch and the surfaces fit it. A column stops after
``stop_after`` consecutive infeasible heights (taller objects are harder: a configuration
that leaves h' free leaves every h < h' free, though the search need not find it); the rest
are stored as pruned. Then :func:`fill_gaps` searches every infeasible sample next to a
feasible one again from its neighbours' optima, which closes the gaps a lost branch leaves.
Tasks run on a ``concurrent.futures`` executor; results do not depend on it.

``height_margin`` asks every sample for that much more free height than its grid height, so
that sizes between grid samples, whose P_T-C the surfaces interpolate, still fit where the
optimum sits on the height constraint (the paper's part 2). ``limit_margin`` likewise has the
search work in joint and fingertip ranges narrowed by that many radians (scores and validity
are then taken against the true ranges), so optima keep clear of the bounds (off by default).
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from offline.grid import GridSpec
from offline.workers import build_pool, stop
from service.core.hand.canonical import arrays_for_model, with_limit_margin
from service.core.hand.model import HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.search.optimal import SearchParams, optimal_configurations
from service.core.solve import ik, layout
from service.core.solve.configurations import solve_configurations
from service.core.solve.quality import QualityParams

WARM_FIRST_STEP = 0.001  # m: a warm start is within ~1 mm of the next optimum
GAP_FILL_AT = 0.95  # share of the sweep's progress reached when the column tasks are done


@dataclass(frozen=True)
class ColumnResult:
    j: int
    rows: np.ndarray  # (n_heights, Q0 + joints), NaN rows where pruned
    evaluations: np.ndarray  # (n_heights,)
    valid: np.ndarray  # (n_heights,) bool


def bottom_row_starts(
    hand: HandModel,
    widths: np.ndarray,
    height: float,
    quality: QualityParams,
    search: SearchParams,
    limit_margin: float = 0.0,
    kind: str = DEFAULT_GRASP_TYPE,
) -> np.ndarray:
    """Optimal P_T-C (n_w, 3) of grasp type ``kind`` along the lowest height, each width
    warm-started from the last and also searched afresh from step (i); the better valid one
    is kept.

    Chaining the columns' starting points keeps neighbouring columns on one branch of optima,
    so the surfaces do not have to follow jumps between local maxima; the fresh search lets
    the chain leave a branch where another one is better (on the LEAP Hand the chain from the
    narrowest widths otherwise holds half the reachable Q over a band of widths). NaN where
    infeasible.
    """
    arrays = with_limit_margin(arrays_for_model(hand, kind), limit_margin)
    warm = replace(search, first_step=min(WARM_FIRST_STEP, search.first_step))
    out = np.full((widths.size, 3), np.nan)
    start: np.ndarray | None = None
    for j, w in enumerate(widths):
        res = optimal_configurations(arrays, [height], [w], quality, search)
        if start is not None:
            chained = optimal_configurations(arrays, [height], [w], quality, warm, starts=start)
            c, f = chained.configurations, res.configurations
            if c.valid[0] and (not f.valid[0] or c.q[0] >= f.q[0]):
                res = chained
        if res.configurations.valid[0]:
            start = res.configurations.reference_points[0:1].copy()
            out[j] = start[0]
        else:
            start = None
    return out


def sweep_column(
    hand: HandModel,
    j: int,
    width: float,
    heights: np.ndarray,
    quality: QualityParams,
    search: SearchParams,
    stop_after: int,
    first_start: np.ndarray | None = None,
    limit_margin: float = 0.0,
    kind: str = DEFAULT_GRASP_TYPE,
) -> ColumnResult:
    true_arrays = arrays_for_model(hand, kind)
    arrays = with_limit_margin(true_arrays, limit_margin)
    rows = np.full((heights.size, layout.row_size(len(hand.actuated_joint_names))), np.nan)
    rows[:, layout.STATUS] = ik.PRUNED
    layout.QUALITY.of_rows(rows)[:] = 0.0
    evals = np.zeros(heights.size, dtype=np.int64)
    valid = np.zeros(heights.size, dtype=bool)
    warm = replace(search, first_step=min(WARM_FIRST_STEP, search.first_step))
    start = first_start if first_start is not None and np.isfinite(first_start).all() else None
    misses = 0
    for i, h in enumerate(heights):
        if start is None:
            res = optimal_configurations(arrays, [h], [width], quality, search)
        else:
            res = optimal_configurations(arrays, [h], [width], quality, warm, starts=start)
            if not res.configurations.valid[0]:  # the branch ended: search afresh
                fresh = optimal_configurations(arrays, [h], [width], quality, search)
                res_evals = res.evaluations + fresh.evaluations
                if fresh.configurations.q[0] > res.configurations.q[0]:
                    res = fresh
                res = replace(res, evaluations=res_evals)
        c = res.configurations
        if limit_margin:  # score the optimum against the true ranges
            c = solve_configurations(true_arrays, [h], [width], c.reference_points, quality)
        rows[i] = c.rows[0]
        evals[i] = res.evaluations[0]
        valid[i] = c.valid[0]
        if valid[i]:
            start = c.reference_points[0:1].copy()
            misses = 0
        else:
            start = None
            misses += 1
            if misses >= stop_after:
                break
    return ColumnResult(j, rows, evals, valid)


@dataclass(frozen=True)
class SweepResult:
    grid: GridSpec
    rows: np.ndarray  # (n_h, n_w, Q0 + joints)
    evaluations: np.ndarray  # (n_h, n_w)
    valid: np.ndarray  # (n_h, n_w) bool: the feasible samples
    height_margin: float = 0.0  # m: extra free height each sample was solved for

    @property
    def heights(self) -> np.ndarray:
        return np.broadcast_to(self.grid.heights[:, None], self.valid.shape)

    @property
    def widths(self) -> np.ndarray:
        return np.broadcast_to(self.grid.widths[None, :], self.valid.shape)


def sweep(
    grid: GridSpec,
    hand: HandModel,
    quality: QualityParams | None = None,
    search: SearchParams | None = None,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: Callable[[float, str], None] | None = None,
    stop_after: int = 3,
    height_margin: float = 0.0,
    limit_margin: float = 0.0,
    kind: str = DEFAULT_GRASP_TYPE,
) -> SweepResult:
    """Solve every grid sample for grasp type ``kind``; ``progress(fraction, phase)`` is
    called per finished column and before gap filling. On an exception (a cancel) columns
    not started are dropped."""
    quality = quality or QualityParams()
    search = search or SearchParams()
    heights = grid.heights + height_margin
    widths = grid.widths
    rows = np.empty((heights.size, widths.size, layout.row_size(len(hand.actuated_joint_names))))
    evals = np.zeros((heights.size, widths.size), dtype=np.int64)
    valid = np.zeros((heights.size, widths.size), dtype=bool)
    own: ProcessPoolExecutor | None = None
    pool: Executor
    if executor is None:
        pool = own = build_pool(workers)
    else:
        pool = executor
    report = progress or (lambda fraction, phase: None)
    try:
        starts = bottom_row_starts(
            hand, widths, float(heights[0]), quality, search, limit_margin, kind
        )
        futures = [
            pool.submit(
                sweep_column,
                hand,
                j,
                float(w),
                heights,
                quality,
                search,
                stop_after,
                starts[j : j + 1],
                limit_margin,
                kind,
            )
            for j, w in enumerate(widths)
        ]
        for done, fut in enumerate(futures, start=1):
            col = fut.result()
            rows[:, col.j] = col.rows
            evals[:, col.j] = col.evaluations
            valid[:, col.j] = col.valid
            report(GAP_FILL_AT * done / len(futures), f"swept {done}/{len(futures)} widths")
        report(GAP_FILL_AT, "filling gaps in the feasible domain")
        fill_gaps(hand, heights, widths, rows, evals, valid, quality, search, limit_margin, kind)
    except BaseException:
        if own is not None:
            stop(own)
        raise
    if own is not None:
        own.shutdown()
    return SweepResult(grid, rows, evals, valid, height_margin)


FILL_PASSES = 20  # each pass can reach one sample further from the samples found before


def fill_gaps(
    hand: HandModel,
    heights: np.ndarray,
    widths: np.ndarray,
    rows: np.ndarray,
    evals: np.ndarray,
    valid: np.ndarray,
    quality: QualityParams,
    search: SearchParams,
    limit_margin: float = 0.0,
    kind: str = DEFAULT_GRASP_TYPE,
) -> int:
    """Search every infeasible sample next to a feasible one again, from each such
    neighbour's optimum, until no sample changes; returns how many became feasible.

    The column sweep stops climbing a width after a few misses and can lose its branch, which
    leaves gaps (single samples, or the top of a column) where a configuration exists: this
    pass closes them. Updates ``rows``, ``evals`` and ``valid`` (n_h, n_w) in place.
    """
    true_arrays = arrays_for_model(hand, kind)
    arrays = with_limit_margin(true_arrays, limit_margin)
    warm = replace(search, first_step=min(WARM_FIRST_STEP, search.first_step))
    tried: set[tuple[int, int, int, int]] = set()
    gained = 0
    n_h, n_w = valid.shape
    for _ in range(FILL_PASSES):
        pairs = []
        for i, j in np.argwhere(~valid):
            for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1)):
                a, b = i + di, j + dj
                if 0 <= a < n_h and 0 <= b < n_w and valid[a, b] and (i, j, a, b) not in tried:
                    pairs.append((int(i), int(j), int(a), int(b)))
        if not pairs:
            break
        tried.update(pairs)
        idx = np.array(pairs)
        h = heights[idx[:, 0]]
        w = widths[idx[:, 1]]
        starts = rows[idx[:, 2], idx[:, 3], layout.REF : layout.REF + 3]
        res = optimal_configurations(arrays, h, w, quality, warm, starts=starts)
        found = res.configurations
        if limit_margin:
            found = solve_configurations(true_arrays, h, w, found.reference_points, quality)
        changed = False
        for k in np.argsort(-found.q):  # the best start of each sample first
            i, j = idx[k, 0], idx[k, 1]
            evals[i, j] += res.evaluations[k]
            if found.valid[k] and not valid[i, j]:
                rows[i, j] = found.rows[k]
                valid[i, j] = True
                gained += 1
                changed = True
        if not changed:
            break
    return gained
