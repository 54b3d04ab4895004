"""Step 2 of the paper: partition the feasible domain and fit W_x, W_y, W_z per region (§2.5).

The paper splits the [height, width] plane "using the gradient method" until every sample is
within the error threshold and every surface-given P_T-C yields a kinematic solution, and it
observes two behaviours: below some height the optimum depends on the width alone (its part 3,
the hand leaves more room than asked), above it the height constraint is active (part 2). The
split here follows that: first the two parts, separated per grid width by the part-3 ceiling
(the highest height whose optimum leaves slack), then within each part a k-d bisection: a
rectangle whose fit fails either test is cut along the height or width line that most lowers
its children's worst fit error (candidates: its quartiles and the line where P_T-C jumps most),
until the tests pass or it is too small to cut. Regions are explicit rectangles of grid cells
tagged with their part.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from offline.sweep import SweepResult
from service.core.hand.arrays import HandArrays
from service.core.hand.model import HandModel
from service.core.solve import layout
from service.core.solve.configurations import solve_configurations
from service.core.solve.quality import QualityParams
from service.core.table.surfaces import QuadraticSurface

MIN_CELLS = 2  # a rectangle narrower than this along an axis is not cut along it
SLACK = 1e-4  # m: free height beyond the asked one that marks an optimum of part 3


@dataclass
class RegionResult:
    index: int
    rows: tuple[int, int]  # height index range, inclusive
    cols: tuple[int, int]  # width index range, inclusive
    coef: np.ndarray | None  # (6, 3) or None when the rectangle holds no feasible sample
    max_error: np.ndarray  # (3,) metres
    rms_error: np.ndarray  # (3,)
    n_samples: int
    part: int = 3  # the paper's part 3 (width-dominated) or 2 (height-dominated)


@dataclass
class PartitionResult:
    regions: list[RegionResult]
    region_of: np.ndarray  # (n_h, n_w) int, -1 outside every fitted region
    reference: np.ndarray  # (n_h, n_w, 3) surface P_T-C at feasible samples (NaN elsewhere)
    q_table: np.ndarray  # (n_h, n_w) Q from the surfaces (NaN where not feasible)
    table_valid: np.ndarray  # (n_h, n_w) bool
    ceiling: np.ndarray  # (n_w,) highest part-3 height per grid width, NaN where none


def _fit(h: np.ndarray, w: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    model = QuadraticSurface().fit(np.stack([h, w], axis=1), ref)
    pred = model.predict(np.stack([h, w], axis=1))
    return model.coef_, pred


def _worst(h: np.ndarray, w: np.ndarray, ref: np.ndarray) -> float:
    if h.size == 0:
        return 0.0
    _, pred = _fit(h, w, ref)
    return float(np.abs(pred - ref).max())


def partition(
    result: SweepResult,
    hand: HandModel | HandArrays,
    quality: QualityParams,
    threshold: float = 0.001,
    max_regions: int = 1000,
) -> PartitionResult:
    """Partition ``result``'s feasible samples; see the module docstring."""
    heights = result.heights
    widths = result.widths
    feasible = result.valid
    optimal_ref = result.rows[..., layout.REF : layout.REF + 3]
    n_h, n_w = feasible.shape
    region_of = np.full((n_h, n_w), -1)
    reference = np.full((n_h, n_w, 3), np.nan)
    q_table = np.full((n_h, n_w), np.nan)
    table_valid = np.zeros((n_h, n_w), dtype=bool)
    regions: list[RegionResult] = []
    slack = result.rows[..., layout.HALLOW] - (heights + result.height_margin)
    part3 = feasible & (slack > SLACK)
    ceiling = np.array(
        [heights[part3[:, j], j].max() if part3[:, j].any() else np.nan for j in range(n_w)]
    )
    with np.errstate(invalid="ignore"):
        below = heights <= ceiling[None, :]
    parts = {3: feasible & below, 2: feasible & ~below}
    for part, pmask in parts.items():
        if not pmask.any():
            continue
        rows_any = np.flatnonzero(pmask.any(axis=1))
        cols_any = np.flatnonzero(pmask.any(axis=0))
        stack = [(int(rows_any[0]), int(rows_any[-1]), int(cols_any[0]), int(cols_any[-1]))]
        while stack:
            i0, i1, j0, j1 = stack.pop()
            sub = (slice(i0, i1 + 1), slice(j0, j1 + 1))
            mask = pmask[sub]
            if not mask.any():
                continue
            h = heights[sub][mask]
            w = widths[sub][mask]
            ref = optimal_ref[sub][mask]
            coef, pred = _fit(h, w, ref)
            err = np.abs(pred - ref)
            configs = solve_configurations(hand, h + result.height_margin, w, pred, quality)
            ok = configs.valid
            can_cut = (i1 - i0 + 1 >= MIN_CELLS or j1 - j0 + 1 >= MIN_CELLS) and (
                len(regions) + len(stack) < max_regions
            )
            if (err.max() > threshold or not ok.all()) and can_cut:
                stack.extend(_best_cut(i0, i1, j0, j1, pmask, heights, widths, optimal_ref))
                continue
            index = len(regions)
            region_of[sub][mask] = index
            reference[sub][mask] = pred
            q_table[sub][mask] = configs.q
            table_valid[sub][mask] = ok
            regions.append(
                RegionResult(
                    index=index,
                    rows=(i0, i1),
                    cols=(j0, j1),
                    coef=coef,
                    max_error=err.max(axis=0),
                    rms_error=np.sqrt((err**2).mean(axis=0)),
                    n_samples=int(mask.sum()),
                    part=part,
                )
            )
    return PartitionResult(regions, region_of, reference, q_table, table_valid, ceiling)


def _best_cut(
    i0: int,
    i1: int,
    j0: int,
    j1: int,
    feasible: np.ndarray,
    heights: np.ndarray,
    widths: np.ndarray,
    ref: np.ndarray,
) -> list[tuple[int, int, int, int]]:
    """The two halves of the cut (at one of a few candidate lines) with the lowest worst error."""
    candidates: list[tuple[tuple[int, int, int, int], tuple[int, int, int, int]]] = []
    block = np.where(
        feasible[i0 : i1 + 1, j0 : j1 + 1, None], ref[i0 : i1 + 1, j0 : j1 + 1], np.nan
    )
    cuts_h = [i0 + max(1, round(f * (i1 - i0 + 1))) - 1 for f in (0.25, 0.5, 0.75)]
    cuts_w = [j0 + max(1, round(f * (j1 - j0 + 1))) - 1 for f in (0.25, 0.5, 0.75)]
    # The paper's "gradient method": also cut where P_T-C jumps most between neighbours.
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore", RuntimeWarning)
        if i1 > i0:
            jump = np.nanmean(np.abs(np.diff(block, axis=0)).max(axis=2), axis=1)
            if np.isfinite(jump).any():
                cuts_h.append(i0 + int(np.nanargmax(jump)))
        if j1 > j0:
            jump = np.nanmean(np.abs(np.diff(block, axis=1)).max(axis=2), axis=0)
            if np.isfinite(jump).any():
                cuts_w.append(j0 + int(np.nanargmax(jump)))
    for c in sorted(set(cuts_h)):
        if i0 <= c < i1:
            candidates.append(((i0, c, j0, j1), (c + 1, i1, j0, j1)))
    for c in sorted(set(cuts_w)):
        if j0 <= c < j1:
            candidates.append(((i0, i1, j0, c), (i0, i1, c + 1, j1)))

    def score(rect: tuple[int, int, int, int]) -> float:
        a0, a1, b0, b1 = rect
        m = feasible[a0 : a1 + 1, b0 : b1 + 1]
        return _worst(
            heights[a0 : a1 + 1, b0 : b1 + 1][m],
            widths[a0 : a1 + 1, b0 : b1 + 1][m],
            ref[a0 : a1 + 1, b0 : b1 + 1][m],
        )

    best = min(candidates, key=lambda pair: max(score(pair[0]), score(pair[1])))
    return [best[0], best[1]]
