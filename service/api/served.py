"""What a query needs in memory: shipped hand models and the active table set of each hand.

A :class:`ServedTable` is immutable; swapping the active set replaces the whole object, so a
request that already holds one finishes on it.

One object's lookup (grid, feasible domain, region, surfaces) has two implementations: the
``GraspTable``'s vectorised methods, which cost ~70 µs for a single object in numpy call
overhead (a quarter of an HTTP request), and scalar Python here, ~2 µs, with the same rules.
When a table is loaded the scalar lookup is checked against the vectorised one on a few
thousand probe sizes (grid points, grid lines, cells, beyond the edges); if they disagree in
any, or the table's domain has a layout this module does not know, that table is served
through the vectorised methods (slower, never wrong) and a warning is logged.
"""

from __future__ import annotations

import itertools
import logging
import math
from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from service.core.hand_model import HandModel, available_hands, load_hand
from service.core.quality import QualityParams
from service.core.structure import HandArrays, arrays_for
from service.core.tables import GraspTable

log = logging.getLogger("service.tables")

# GraspTable's tolerances: grid ends (sizes computed from floats on an end count as inside)
# and grid points (a query on a grid point uses that point alone).
EDGE_TOL = 1e-12
POINT_TOL = 1e-9
N_PROBES = 4000  # probe sizes per self-check: ~20 ms at load, not per request


@dataclass(frozen=True)
class HandContext:
    """A shipped hand, its kernels' arrays and the per-answer constants, built once."""

    model: HandModel
    arrays: HandArrays
    joint_names: list[str]
    limits: list[tuple[float, float]]

    @property
    def name(self) -> str:
        return self.model.name


@lru_cache(maxsize=16)
def hand_context(name: str) -> HandContext:
    """The context of a shipped hand; ``KeyError`` for an unknown one."""
    model = load_hand(name)
    names = model.actuated_joint_names
    limits = [(model.joint(n).lower, model.joint(n).upper) for n in names]
    return HandContext(model, arrays_for(name), names, limits)


@lru_cache(maxsize=1)
def shipped_hands() -> frozenset[str]:
    return frozenset(available_hands())


@dataclass(frozen=True)
class Lookup:
    """Where one size falls: inside the grid, feasible, its region and P_T-C (m, in O)."""

    in_grid: bool
    feasible: bool
    region: int  # -1: no fitted region holds it
    reference: tuple[float, float, float] | None


def _cell(axis: list[float], x: float) -> tuple[int, int]:
    """Grid indices below and above ``x`` (equal on a grid point), as ``tables._cell``."""
    n = len(axis)
    above = min(max(bisect_left(axis, x - POINT_TOL), 0), n - 1)
    if abs(axis[above] - x) <= POINT_TOL:
        return above, above
    return min(max(above - 1, 0), n - 1), above


def _interp(x: float, xp: list[float], fp: list[float]) -> float:
    """``numpy.interp`` for one point, NaN handling included."""
    if x <= xp[0]:
        return fp[0]
    if x >= xp[-1]:
        return fp[-1]
    j = bisect_right(xp, x) - 1
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if math.isnan(value):
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if math.isnan(value) and fp[j] == fp[j + 1]:
            value = fp[j]
    return value


class ScalarLookup:
    """The rules of ``GraspTable`` for one size at a time, in plain Python."""

    def __init__(self, table: GraspTable) -> None:
        (self.h0, self.h1, _), (self.w0, self.w1, _) = table.grid["height"], table.grid["width"]
        domain = table.domain
        self.heights = [float(v) for v in domain["heights"]]
        self.widths = [float(v) for v in domain["widths"]]
        mask = [[False] * len(self.widths) for _ in self.heights]
        for j, runs in enumerate(domain["runs"]):
            for first, count in runs:
                for i in range(int(first), int(first) + int(count)):
                    mask[i][j] = True
        self.mask = mask
        ceiling = domain.get("part3_ceiling") or [None] * len(self.widths)
        self.ceiling = [math.nan if c is None else float(c) for c in ceiling]
        regions = [
            (
                r.index,
                *(float(v) for v in r.bounds["height"]),
                *(float(v) for v in r.bounds["width"]),
                float(r.bounds.get("part", 3)),
                r.coefficients().tolist(),
            )
            for r in table.regions
            if r.coef_x
        ]
        # Strips between consecutive region width bounds, each with the regions (in table
        # order, so the first match is the table's) that cover it: a full build has ~170
        # regions, a strip a handful.
        edges = sorted({r[3] for r in regions} | {r[4] for r in regions})
        self.edges = edges
        self.strips = [
            [r for r in regions if r[3] <= lo and hi <= r[4]]
            for lo, hi in itertools.pairwise(edges)
        ]

    def __call__(self, h: float, w: float) -> Lookup:
        tol = EDGE_TOL
        in_grid = self.h0 - tol <= h <= self.h1 + tol and self.w0 - tol <= w <= self.w1 + tol
        i0, i1 = _cell(self.heights, h)
        j0, j1 = _cell(self.widths, w)
        m = self.mask
        feasible = in_grid and m[i0][j0] and m[i0][j1] and m[i1][j0] and m[i1][j1]
        # The part (3 up to the part-3 ceiling at this width, 2 above), then the rectangle.
        part = 3.0 if h <= _interp(w, self.widths, self.ceiling) + EDGE_TOL else 2.0
        strip = bisect_right(self.edges, w) - 1
        candidates = self.strips[strip] if 0 <= strip < len(self.strips) else ()
        for index, h_lo, h_hi, w_lo, w_hi, r_part, c in candidates:
            if h_lo <= h < h_hi and w_lo <= w < w_hi and r_part == part:
                t = (h * h, w * w, h * w, h, w, 1.0)
                ref = tuple(
                    t[0] * c[0][k] + t[1] * c[1][k] + t[2] * c[2][k]
                    + t[3] * c[3][k] + t[4] * c[4][k] + t[5] * c[5][k]
                    for k in range(3)
                )  # fmt: skip
                return Lookup(in_grid, feasible, index, ref)  # type: ignore[arg-type]
        return Lookup(in_grid, feasible, -1, None)


class VectorLookup:
    """One size through the ``GraspTable``'s own vectorised methods."""

    def __init__(self, table: GraspTable) -> None:
        self.table = table

    def __call__(self, h: float, w: float) -> Lookup:
        hs, ws = np.array([h]), np.array([w])
        t = self.table
        region = int(t.region_of(hs, ws)[0])
        ref = t.reference_points(hs, ws)[0]
        return Lookup(
            bool(t.in_grid(hs, ws)[0]),
            bool(t.feasible(hs, ws)[0]),
            region,
            None if region < 0 else (float(ref[0]), float(ref[1]), float(ref[2])),
        )


def probe_sizes(table: GraspTable, n: int = N_PROBES) -> tuple[np.ndarray, np.ndarray]:
    """Sizes where the two lookups must agree: on and between grid lines, and outside."""
    rng = np.random.default_rng(0)  # the same probes every load
    (h0, h1, hs), (w0, w1, ws) = table.grid["height"], table.grid["width"]
    gh = h0 + hs * np.arange(round((h1 - h0) / hs) + 1)
    gw = w0 + ws * np.arange(round((w1 - w0) / ws) + 1)
    k = n // 4
    free_h = rng.uniform(h0 - 2 * hs, h1 + 2 * hs, k)
    free_w = rng.uniform(w0 - 2 * ws, w1 + 2 * ws, k)
    on_h, on_w = rng.choice(gh, k), rng.choice(gw, k)
    h = np.concatenate([free_h, on_h, on_h, free_h])
    w = np.concatenate([free_w, on_w, free_w, on_w])
    return h, w


def _agree(a: Lookup, b: Lookup) -> bool:
    if (a.in_grid, a.feasible, a.region) != (b.in_grid, b.feasible, b.region):
        return False
    if a.reference is None or b.reference is None:
        return a.reference is b.reference
    return all(math.isclose(x, y, rel_tol=1e-9, abs_tol=1e-12) for x, y in zip(a.reference,
               b.reference, strict=True))  # fmt: skip


def checked_lookup(table: GraspTable) -> ScalarLookup | VectorLookup:
    """The scalar lookup if it agrees with the table's own methods, else those methods."""
    vector = VectorLookup(table)
    try:
        scalar = ScalarLookup(table)
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        log.warning(
            "table layout unknown to the scalar lookup; serving it vectorised",
            extra={"version": table.version, "error": repr(exc)},
        )
        return vector
    heights, widths = probe_sizes(table)
    in_grid = table.in_grid(heights, widths)
    feasible = table.feasible(heights, widths)
    region = table.region_of(heights, widths)
    refs = table.reference_points(heights, widths)
    for k, (h, w) in enumerate(zip(heights.tolist(), widths.tolist(), strict=True)):
        ref = None if region[k] < 0 else tuple(refs[k].tolist())
        expected = Lookup(bool(in_grid[k]), bool(feasible[k]), int(region[k]), ref)  # type: ignore[arg-type]
        got = scalar(h, w)
        if not _agree(got, expected):
            log.warning(
                "scalar lookup disagrees with the table; serving it vectorised",
                extra={"version": table.version, "height": h, "width": w,
                       "scalar": repr(got), "table": repr(expected)},
            )  # fmt: skip
            return vector
    return scalar


@dataclass(frozen=True)
class ServedTable:
    """An active table set with its hand, ready for queries."""

    table: GraspTable
    hand: HandContext
    quality: QualityParams
    lookup: ScalarLookup | VectorLookup
    grid_height: tuple[float, float]
    grid_width: tuple[float, float]

    @property
    def version(self) -> int:
        return self.table.version

    @classmethod
    def from_table(cls, table: GraspTable) -> ServedTable:
        grid = table.grid
        return cls(
            table=table,
            hand=hand_context(table.hand),
            quality=QualityParams.from_dict(table.quality),
            lookup=checked_lookup(table),
            grid_height=(float(grid["height"][0]), float(grid["height"][1])),
            grid_width=(float(grid["width"][0]), float(grid["width"][1])),
        )

    def height_span(self, w: float) -> tuple[float, float] | None:
        """The feasible grid heights at the grid width nearest ``w`` (for messages), or None."""
        domain: dict[str, Any] = self.table.domain
        try:
            widths = np.asarray(domain["widths"], dtype=float)
            heights = np.asarray(domain["heights"], dtype=float)
            runs = domain["runs"][int(np.argmin(np.abs(widths - w)))]
        except (KeyError, TypeError, ValueError, IndexError):
            return None
        if not runs:
            return None
        first = int(runs[0][0])
        last = int(runs[-1][0]) + int(runs[-1][1]) - 1
        return float(heights[first]), float(heights[last])
