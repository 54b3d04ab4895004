"""Compiled online path: where a size falls (grid, feasible domain, region), the surfaces
W_x, W_y, W_z, then steps (ii)–(vii).

This is the one implementation of the table lookup:
:class:`service.core.table.grasp_table.GraspTable` calls it for one size or a batch, so the
per-object cost is the kernels' and not Python's.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from service.core.hand.arrays import FloatArray, HandArrays
from service.core.kinematics.tree import pose_scratch
from service.core.solve.ik import NO_REGION, is_valid
from service.core.solve.layout import HALLOW, INLIM, STATUS
from service.core.solve.steps import solve_one

EDGE_TOL = 1e-12  # m: grid ends computed from floats count as inside
POINT_TOL = 1e-9  # m: a query this close to a grid line uses that line alone


class TableArrays(NamedTuple):
    """A table set's lookup data for the kernels."""

    grid: FloatArray  # (4,) height min, max, width min, max (m)
    heights: FloatArray  # (n_h,) grid heights
    widths: FloatArray  # (n_w,) grid widths
    mask: np.ndarray  # (n_h, n_w) bool: feasible samples
    ceiling: FloatArray  # (n_w,) part-3 ceiling per width, NaN where none
    bounds: FloatArray  # (R, 5) height lo, hi, width lo, hi, part
    coefs: FloatArray  # (R, 6, 3) surface coefficients, columns x, y, z
    region_index: np.ndarray  # (R,) region index of each row
    raster: np.ndarray  # (2, n_h, n_w) region row per grid sample, parts 3 and 2; -1: none


@njit(cache=True, nogil=True)
def _cell(axis: FloatArray, x: float) -> tuple[int, int]:
    """Grid indices below and above x (equal when x is on a grid line)."""
    n = axis.shape[0]
    above: Any = min(max(np.searchsorted(axis, x - POINT_TOL), 0), n - 1)
    if abs(axis[above] - x) <= POINT_TOL:
        return above, above
    return max(above - 1, 0), above


@njit(cache=True, nogil=True)
def _nearest(axis: FloatArray, x: float) -> int:
    """Index of the grid line nearest x on a uniform axis (half-way rounds up), clipped."""
    n = axis.shape[0]
    if n == 1:
        return 0
    k = math.floor((x - axis[0]) / (axis[1] - axis[0]) + 0.5)
    return min(max(k, 0), n - 1)


@njit(cache=True, nogil=True)
def _ceiling_at(t: TableArrays, w: float) -> float:
    """The part-3 ceiling interpolated between grid widths (NaN if either side has none)."""
    j0, j1 = _cell(t.widths, w)
    if j0 == j1 or w <= t.widths[0] or w >= t.widths[-1]:
        return t.ceiling[j1] if w > t.widths[0] else t.ceiling[0]
    a = (w - t.widths[j0]) / (t.widths[j1] - t.widths[j0])
    return t.ceiling[j0] + a * (t.ceiling[j1] - t.ceiling[j0])


@njit(cache=True, nogil=True)
def locate(t: TableArrays, h: float, w: float) -> tuple[bool, bool, int]:
    """(inside the grid, feasible, region row or -1) of one size.

    Feasible: every grid sample at the corners of its cell is. Region: the part first (3 up
    to the part-3 ceiling at this width, 2 above), then the region of the nearest grid sample
    in that part whose rectangle holds the size, else the other part's.
    """
    g = t.grid
    in_grid = g[0] - EDGE_TOL <= h <= g[1] + EDGE_TOL and g[2] - EDGE_TOL <= w <= g[3] + EDGE_TOL
    i0, i1 = _cell(t.heights, h)
    j0, j1 = _cell(t.widths, w)
    m = t.mask
    feasible = in_grid and m[i0, j0] and m[i0, j1] and m[i1, j0] and m[i1, j1]
    c = _ceiling_at(t, w)
    part = 3.0 if (not math.isnan(c)) and h <= c + EDGE_TOL else 2.0
    # Regions tile each part in rectangles reaching half a step past their outer samples, so
    # the region holding a size is the one of its nearest grid sample (then checked).
    i = _nearest(t.heights, h)
    j = _nearest(t.widths, w)
    # Near the ceiling the interpolated part and the nearest sample's can differ: then the
    # other part's region holding the size serves.
    for p in (part, 5.0 - part):
        r = t.raster[0 if p == 3.0 else 1, i, j]
        if r >= 0:
            b = t.bounds[r]
            if b[0] <= h < b[1] and b[2] <= w < b[3]:
                return in_grid, feasible, r
    return in_grid, feasible, -1


@njit(cache=True, nogil=True)
def surface_point(t: TableArrays, r: int, h: float, w: float, out: FloatArray) -> None:
    """P_T-C of region row ``r`` at (h, w) into ``out`` (3,)."""
    terms = (h * h, w * w, h * w, h, w, 1.0)
    for k in range(3):
        acc = 0.0
        for i in range(6):
            acc += terms[i] * t.coefs[r, i, k]
        out[k] = acc


@njit(cache=True, nogil=True)
def locate_many(
    t: TableArrays,
    heights: FloatArray,
    widths: FloatArray,
    in_grid: np.ndarray,
    feasible: np.ndarray,
    regions: np.ndarray,
    refs: FloatArray,
) -> None:
    """:func:`locate` and :func:`surface_point` for a batch; NaN refs where no region."""
    for s in range(heights.shape[0]):
        g, f, r = locate(t, heights[s], widths[s])
        in_grid[s] = g
        feasible[s] = f
        if r >= 0:
            regions[s] = t.region_index[r]
            surface_point(t, r, heights[s], widths[s], refs[s])
        else:
            regions[s] = -1
            refs[s, :] = np.nan


@njit(cache=True, nogil=True)
def table_solve_many(
    t: TableArrays,
    heights: FloatArray,
    widths: FloatArray,
    hand: HandArrays,
    decay: FloatArray,
    out: FloatArray,
    regions: np.ndarray,
    valid: np.ndarray,
) -> None:
    """For each object: its region, P_T-C from the surfaces, the configuration into ``out``
    (n, Q0 + joints), the region index (-1: none, status NO_REGION) and validity."""
    rot, pos = pose_scratch(hand.kin)
    tc = np.empty(3)
    for s in range(heights.shape[0]):
        h = heights[s]
        w = widths[s]
        _, _, r = locate(t, h, w)
        if r < 0:
            out[s, :] = 0.0
            out[s, STATUS] = NO_REGION
            regions[s] = -1
            valid[s] = False
            continue
        surface_point(t, r, h, w, tc)
        solve_one(h, w, tc, hand, decay, out[s], rot, pos)
        regions[s] = t.region_index[r]
        valid[s] = is_valid(out[s, STATUS], out[s, INLIM], out[s, HALLOW], h)


# table_solve_one's answer when it solves nothing (a region index is >= 0).
NO_FITTED_REGION = -1
OUTSIDE_GRID = -2
OUTSIDE_DOMAIN = -3


@njit(cache=True, nogil=True)
def table_solve_one(
    t: TableArrays, h: float, w: float, hand: HandArrays, decay: FloatArray, out: FloatArray
) -> int:
    """One object in one call (a request's whole table path): the region index with its
    configuration in ``out`` (Q0 + joints,), or OUTSIDE_GRID, OUTSIDE_DOMAIN or NO_FITTED_REGION."""
    in_grid, feasible, r = locate(t, h, w)
    if not in_grid:
        return OUTSIDE_GRID
    if not feasible:
        return OUTSIDE_DOMAIN
    if r < 0:
        return NO_FITTED_REGION
    rot, pos = pose_scratch(hand.kin)
    tc = np.empty(3)
    surface_point(t, r, h, w, tc)
    solve_one(h, w, tc, hand, decay, out, rot, pos)
    return int(t.region_index[r])


__all__ = [
    "NO_FITTED_REGION",
    "NO_REGION",
    "OUTSIDE_DOMAIN",
    "OUTSIDE_GRID",
    "TableArrays",
    "locate",
    "locate_many",
    "table_solve_many",
    "table_solve_one",
]
