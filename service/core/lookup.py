"""Compiled online path: region lookup, the surfaces W_x, W_y, W_z, then steps (ii)–(vii).

One call for one object or a batch, so the per-object cost is the kernels' and not Python's.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from service.core.ik import HALLOW, INLIM, OK, ROW, STATUS
from service.core.steps import solve_one
from service.core.structure import FloatArray, HandArrays

NO_REGION = 8  # status: no fitted region holds the size


@njit(cache=True)
def _interp(x: float, xs: FloatArray, ys: FloatArray) -> float:
    n = xs.shape[0]
    if x <= xs[0]:
        return ys[0]
    if x >= xs[n - 1]:
        return ys[n - 1]
    i = np.searchsorted(xs, x) - 1
    t = (x - xs[i]) / (xs[i + 1] - xs[i])
    return ys[i] + t * (ys[i + 1] - ys[i])  # NaN at either end gives NaN: part 2


@njit(cache=True)
def table_solve_many(
    heights: FloatArray,
    widths: FloatArray,
    bounds: FloatArray,
    coefs: FloatArray,
    index: np.ndarray,
    grid_widths: FloatArray,
    ceiling: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    out: FloatArray,
    regions: np.ndarray,
    valid: np.ndarray,
) -> None:
    """For each object: the region (part by the ceiling, then the rectangle), P_T-C from its
    surfaces, the configuration into ``out`` (n, ROW), the region index and validity."""
    n_links = hand.link_parent.shape[0]
    rot = np.zeros((n_links, 3, 3))
    pos = np.zeros((n_links, 3))
    work = np.zeros((2, 3, 3))
    tc = np.empty(3)
    for s in range(heights.shape[0]):
        h = heights[s]
        w = widths[s]
        c = _interp(w, grid_widths, ceiling)
        part = 3.0 if h <= c + 1e-12 else 2.0
        found = -1
        for r in range(bounds.shape[0]):
            b = bounds[r]
            if b[4] == part and b[0] <= h < b[1] and b[2] <= w < b[3]:
                found = r
                break
        if found < 0:
            out[s, :] = 0.0
            out[s, STATUS] = NO_REGION
            regions[s] = -1
            valid[s] = False
            continue
        terms = (h * h, w * w, h * w, h, w, 1.0)
        for k in range(3):
            acc = 0.0
            for t in range(6):
                acc += terms[t] * coefs[found, t, k]
            tc[k] = acc
        solve_one(h, w, tc, hand, decay, out[s], rot, pos, work)
        regions[s] = index[found]
        valid[s] = out[s, STATUS] == OK and out[s, INLIM] > 0.5 and out[s, HALLOW] >= h - 1e-12


__all__ = ["NO_REGION", "ROW", "table_solve_many"]
