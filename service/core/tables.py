"""A published table set in memory: grid, feasible domain, regions and their surfaces.

Regions are axis-aligned rectangles of the [height, width] plane that tile the grid (a k-d
partition, see offline/partition.py), each with three second-order surfaces W_x, W_y, W_z of
P_T-C. The feasible domain is stored per grid width as the lowest and highest feasible grid
height, so an ungraspable size is known without solving.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from service.core.ik import REF, ROW
from service.core.lookup import table_solve_many
from service.core.quality import QualityParams
from service.core.search import SearchParams, optimal_configurations
from service.core.solver import Configurations, check_sizes
from service.core.structure import FloatArray, arrays_for
from service.core.surfaces import design_matrix


@dataclass(frozen=True)
class RegionFit:
    """One region: its rectangle (metres) and the coefficients of W_x, W_y, W_z."""

    index: int
    bounds: dict[str, Any]  # {"height": [lo, hi], "width": [lo, hi], "part": 2 | 3, ...}
    coef_x: list[float]
    coef_y: list[float]
    coef_z: list[float]
    max_error: dict[str, float]
    n_samples: int

    def coefficients(self) -> FloatArray:
        """(6, 3) coefficients, columns x, y, z."""
        return np.array([self.coef_x, self.coef_y, self.coef_z], dtype=float).T


@dataclass(frozen=True)
class GraspTable:
    """What the online path needs of one table set; every method is vectorised over (n,)."""

    version: int
    hand: str
    grid: dict[str, list[float]]  # {"height": [min, max, step], "width": [min, max, step]}
    regions: list[RegionFit]
    domain: dict[str, Any]  # {"heights", "widths", "runs": [[[first, count], ...] per width]}
    quality: dict[str, float]

    def __post_init__(self) -> None:
        fitted = [r for r in self.regions if r.coef_x]
        bounds = np.array(
            [r.bounds["height"] + r.bounds["width"] + [r.bounds.get("part", 3)] for r in fitted],
            dtype=float,
        ).reshape(-1, 5)
        ceiling = self.domain.get("part3_ceiling") or [None] * len(self.domain["widths"])
        object.__setattr__(
            self, "_ceiling", np.array([np.nan if c is None else c for c in ceiling], float)
        )
        coefs = np.array([r.coefficients() for r in fitted]).reshape(-1, 6, 3)
        heights = np.asarray(self.domain["heights"], dtype=float)
        widths = np.asarray(self.domain["widths"], dtype=float)
        mask = np.zeros((heights.size, widths.size), dtype=bool)
        for j, runs in enumerate(self.domain["runs"]):
            for first, count in runs:
                mask[first : first + count, j] = True
        object.__setattr__(self, "_bounds", bounds)
        object.__setattr__(self, "_coefs", coefs)
        object.__setattr__(self, "_index", np.array([r.index for r in fitted], dtype=np.int64))
        object.__setattr__(self, "_heights", heights)
        object.__setattr__(self, "_widths", widths)
        object.__setattr__(self, "_mask", mask)
        decay = QualityParams.from_dict(self.quality).as_array()
        object.__setattr__(self, "_decay", decay)

    @classmethod
    def from_store(cls, table_set: Any, region_rows: list[Any]) -> GraspTable:
        """From the ORM rows of a table set and its regions."""
        regions = [
            RegionFit(
                index=int(r.index),
                bounds=r.bounds,
                coef_x=list(r.coef_x or []),
                coef_y=list(r.coef_y or []),
                coef_z=list(r.coef_z or []),
                max_error=dict(r.max_error or {}),
                n_samples=int(r.n_samples),
            )
            for r in region_rows
        ]
        params = table_set.params
        return cls(
            version=int(table_set.version),
            hand=str(table_set.hand),
            grid=params["grid"],
            regions=regions,
            domain=table_set.domain,
            quality=params["quality"],
        )

    def in_grid(self, heights: object, widths: object) -> np.ndarray:
        h = np.asarray(heights, dtype=float)
        w = np.asarray(widths, dtype=float)
        (h0, h1, _), (w0, w1, _) = self.grid["height"], self.grid["width"]
        tol = 1e-12  # grid ends computed from floats: keep the end points inside
        return (h >= h0 - tol) & (h <= h1 + tol) & (w >= w0 - tol) & (w <= w1 + tol)

    def feasible(self, heights: object, widths: object) -> np.ndarray:
        """Inside the graspable domain: the grid samples at the corners of its cell are."""
        h = np.atleast_1d(np.asarray(heights, dtype=float))
        w = np.atleast_1d(np.asarray(widths, dtype=float))
        i0, i1 = _cell(self._heights, h)  # type: ignore[attr-defined]
        j0, j1 = _cell(self._widths, w)  # type: ignore[attr-defined]
        m = self._mask  # type: ignore[attr-defined]
        corners = m[i0, j0] & m[i0, j1] & m[i1, j0] & m[i1, j1]
        return self.in_grid(h, w) & corners

    def region_of(self, heights: object, widths: object) -> np.ndarray:
        """Index of the fitted region holding each size, -1 where none does."""
        h = np.atleast_1d(np.asarray(heights, dtype=float))[:, None]
        w = np.atleast_1d(np.asarray(widths, dtype=float))[:, None]
        b = self._bounds  # type: ignore[attr-defined]
        # the part (3 below the part-3 ceiling, 2 above) first, then the rectangle
        with np.errstate(invalid="ignore"):
            ceiling = np.interp(w[:, 0], self._widths, self._ceiling)  # type: ignore[attr-defined]
            part = np.where(h[:, 0] <= ceiling + 1e-12, 3.0, 2.0)[:, None]
        inside = (h >= b[:, 0]) & (h < b[:, 1]) & (w >= b[:, 2]) & (w < b[:, 3])
        inside &= part == b[:, 4]
        found = inside.any(axis=1)
        first = np.argmax(inside, axis=1)
        return np.where(found, self._index[first], -1)  # type: ignore[attr-defined]

    def reference_points(self, heights: object, widths: object) -> FloatArray:
        """P_T-C (n, 3) from the region's surfaces; NaN rows where no region holds the size."""
        h = np.atleast_1d(np.asarray(heights, dtype=float))
        w = np.atleast_1d(np.asarray(widths, dtype=float))
        region = self.region_of(h, w)
        slot = np.searchsorted(self._index, region)  # type: ignore[attr-defined]
        slot = np.clip(slot, 0, max(len(self._index) - 1, 0))  # type: ignore[attr-defined]
        a = design_matrix(h, w)
        out = np.full((h.size, 3), np.nan)
        ok = region >= 0
        if ok.any():
            out[ok] = np.einsum("nk,nkc->nc", a[ok], self._coefs[slot[ok]])  # type: ignore[attr-defined,arg-type]
        return out


def _cell(axis: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices of the grid points below and above x (equal when x is on the grid)."""
    n = axis.size
    tol = 1e-9  # m: a query on a grid point uses that point alone
    above = np.clip(np.searchsorted(axis, x - tol), 0, n - 1)
    on = np.abs(axis[above] - x) <= tol
    below = np.where(on, above, np.clip(above - 1, 0, n - 1))
    return below, above


# A table point that misses validity does so by a hair (a joint a fraction of a degree past its
# bound where the optimum sits on the bound, or a fraction of a millimetre of height): a short
# greedy climb from it, with steps this small, finds a valid neighbour.
REFINE_SEARCH = SearchParams(first_step=0.00025, last_step=0.0000625, max_evals=120)


def table_configurations(
    table: GraspTable, heights: object, widths: object, refine: bool = True
) -> tuple[Configurations, np.ndarray]:
    """The online answer: P_T-C from the surfaces, then steps (ii)–(vii), compiled in one call.

    With ``refine``, sizes whose table configuration is not valid are refined by a short
    greedy search started at the table's P_T-C (no probe lattice); returns the configurations
    and the mask of refined sizes. Rows of sizes outside every region have status
    ``NO_REGION``.
    """
    h, w = check_sizes(heights, widths)
    n = h.shape[0]
    out = np.empty((n, ROW))
    regions = np.empty(n, dtype=np.int64)
    valid = np.empty(n, dtype=np.bool_)
    table_solve_many(
        h,
        w,
        table._bounds,  # type: ignore[attr-defined]
        table._coefs,  # type: ignore[attr-defined]
        table._index,  # type: ignore[attr-defined]
        table._widths,  # type: ignore[attr-defined]
        table._ceiling,  # type: ignore[attr-defined]
        arrays_for(table.hand),
        table._decay,  # type: ignore[attr-defined]
        out,
        regions,
        valid,
    )
    refined = ~valid & (regions >= 0) & refine
    if refined.any():
        better = optimal_configurations(
            table.hand,
            h[refined],
            w[refined],
            QualityParams.from_dict(table.quality),
            REFINE_SEARCH,
            starts=out[refined, REF : REF + 3],
        ).configurations
        out[refined] = better.rows
    return Configurations(h, w, out), refined


def optimal_with_table(
    table: GraspTable | None, hand: str, heights: object, widths: object, quality: QualityParams
) -> Configurations:
    """``method="optimal"``: the full search for each object, as the build runs it.

    The build warm-starts each sample from its neighbour's optimum; a lone object has none, so
    besides the cold search from step (i) the search is also started from the table's P_T-C
    when a table covers the size. The better of the two (valid first, then higher Q) is kept.
    """
    h, w = check_sizes(heights, widths)
    cold = optimal_configurations(hand, h, w, quality).configurations
    if table is None:
        return cold
    refs = table.reference_points(h, w)
    has = np.isfinite(refs).all(axis=1)
    if not has.any():
        return cold
    warm = optimal_configurations(hand, h[has], w[has], quality, starts=refs[has]).configurations
    rows = cold.rows.copy()
    key_cold = cold.valid[has] * 2.0 + cold.q[has]
    key_warm = warm.valid * 2.0 + warm.q
    better = key_warm > key_cold
    idx = np.flatnonzero(has)[better]
    rows[idx] = warm.rows[better]
    return Configurations(h, w, rows)
