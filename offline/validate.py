"""Validation of a partition: Q from the surfaces against the optimal Q (the paper's Fig. 9b)."""

from __future__ import annotations

from typing import Any

import numpy as np

from offline.partition import PartitionResult
from offline.sweep import SweepResult
from service.core.solve import layout
from service.core.solve.configurations import solve_configurations
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import GraspTable, optimal_with_table, table_configurations


def ratio_stats(q_table: np.ndarray, q_opt: np.ndarray) -> dict[str, Any]:
    ratio = q_table / np.where(q_opt > 0, q_opt, np.nan)
    ratio = ratio[np.isfinite(ratio)]
    if ratio.size == 0:
        return {"n": 0}
    return {
        "n": int(ratio.size),
        "median": float(np.median(ratio)),
        "p5": float(np.percentile(ratio, 5)),
        "min": float(ratio.min()),
        "mean": float(ratio.mean()),
    }


def grid_stats(sweep: SweepResult, part: PartitionResult) -> dict[str, Any]:
    feasible = sweep.valid
    q_opt = sweep.rows[..., layout.QUAL][feasible]
    return {
        "q_ratio_grid": ratio_stats(part.q_table[feasible], q_opt),
        "table_valid_fraction": float(part.table_valid[feasible].mean()) if feasible.any() else 0,
        "n_invalid_from_surfaces": int((~part.table_valid[feasible]).sum()),
        "max_fit_error": float(max((r.max_error.max() for r in part.regions), default=0.0)),
    }


def off_grid_stats(
    table: GraspTable,
    quality: QualityParams,
    n: int = 200,
    seed: int = 0,
) -> dict[str, Any]:
    """Q_table / Q_optimal at ``n`` random feasible sizes off the grid (fixed seed)."""
    rng = np.random.default_rng(seed)
    (h0, h1, _), (w0, w1, _) = table.grid["height"], table.grid["width"]
    h_list: list[float] = []
    w_list: list[float] = []
    for _ in range(200):  # rejection sampling in the domain's bounding box
        hs = rng.uniform(h0, h1, 4096)
        ws = rng.uniform(w0, w1, 4096)
        keep = table.feasible(hs, ws)
        h_list += hs[keep].tolist()
        w_list += ws[keep].tolist()
        if len(h_list) >= n:
            break
    h = np.array(h_list[:n])
    w = np.array(w_list[:n])
    if h.size == 0:
        return {"n": 0}
    raw = solve_configurations(table.hand_arrays, h, w, table.reference_points(h, w), quality)
    served, refined = table_configurations(table, h, w)
    # The reference is what method="optimal" answers: the search from step (i) and from the
    # table's P_T-C, the better kept. Sizes where even that finds no valid configuration have
    # no reference; they are counted, not hidden.
    opt = optimal_with_table(table, table.hand_arrays, h, w, quality)
    q_opt = np.where(opt.valid, opt.q, np.nan)
    stats = ratio_stats(np.where(served.valid, served.q, 0.0), q_opt)
    stats["surfaces_only"] = ratio_stats(np.where(raw.valid, raw.q, 0.0), q_opt)
    stats["n_sizes"] = int(h.size)
    stats["n_without_reference"] = int((~opt.valid).sum())
    stats["table_valid_fraction"] = float(served.valid.mean())
    stats["surfaces_only_valid_fraction"] = float(raw.valid.mean())
    stats["refined_fraction"] = float(refined.mean())
    stats["optimal_valid_fraction"] = float(opt.valid.mean())
    return stats
