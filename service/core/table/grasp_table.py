"""A published table set in memory: grid, feasible domain, regions and their surfaces.

Regions are axis-aligned rectangles of the [height, width] plane that tile the grid (a k-d
partition, see offline/partition.py), each with three second-order surfaces W_x, W_y, W_z of
P_T-C. The feasible domain is stored per grid width as the lowest and highest feasible grid
height, so an ungraspable size is known without solving.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from service.core.answer import PhysicsSummary
from service.core.hand.arrays import FloatArray, HandArrays
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.kinematics.tree import kinematics_for
from service.core.postures.compute import (
    execution_values,
    finger_arrays_for,
    postures_row_size,
)
from service.core.search.optimal import SearchParams, optimal_configurations
from service.core.solve.configurations import Configurations, check_sizes
from service.core.solve.layout import REF, row_size
from service.core.solve.quality import QualityParams
from service.core.table.lookup import (
    TableArrays,
    locate,
    locate_many,
    surface_point,
    table_solve_many,
    table_solve_one,
)
from service.core.table.path import CLIMBED, NOT_VALID, pack, table_solve_postures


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
    """What the online path needs of one table set: ``locate`` for one size, the other
    methods vectorised over (n,)."""

    version: int
    model: HandModel  # the hand the set was built and fitted with
    grid: dict[str, list[float]]  # {"height": [min, max, step], "width": [min, max, step]}
    regions: list[RegionFit]
    domain: dict[str, Any]  # {"heights", "widths", "runs": [[[first, count], ...] per width]}
    quality: dict[str, float]
    # the build's MuJoCo checks (offline/physics.py summary; None: the set was not checked)
    physics: dict[str, Any] | None = field(default=None, repr=False, compare=False)
    grasp_type: str = DEFAULT_GRASP_TYPE  # the set's grasp type (service.core.hand.roles)
    hand_arrays: HandArrays = field(init=False, repr=False, compare=False)
    physics_regions: dict[int, PhysicsSummary] = field(init=False, repr=False, compare=False)
    physics_execution: Execution | None = field(init=False, repr=False, compare=False)

    @property
    def hand(self) -> str:
        return self.model.name

    @property
    def row_size(self) -> int:
        return row_size(self.hand_arrays.limits.shape[0])

    def __post_init__(self) -> None:
        fitted = [r for r in self.regions if r.coef_x]
        bounds = np.array(
            [r.bounds["height"] + r.bounds["width"] + [r.bounds.get("part", 3)] for r in fitted],
            dtype=float,
        ).reshape(-1, 5)
        widths = np.asarray(self.domain["widths"], dtype=float)
        ceiling = self.domain.get("part3_ceiling") or [None] * widths.size
        heights = np.asarray(self.domain["heights"], dtype=float)
        mask = np.zeros((heights.size, widths.size), dtype=np.bool_)
        for j, runs in enumerate(self.domain["runs"]):
            for first, count in runs:
                mask[first : first + count, j] = True
        (h0, h1, _), (w0, w1, _) = self.grid["height"], self.grid["width"]
        raster = np.full((2, heights.size, widths.size), -1, dtype=np.int64)
        for row, r in enumerate(fitted):
            (i0, i1), (j0, j1) = r.bounds["rows"], r.bounds["cols"]
            raster[0 if r.bounds.get("part", 3) == 3 else 1, i0 : i1 + 1, j0 : j1 + 1] = row
        arrays = TableArrays(
            grid=np.array([h0, h1, w0, w1], dtype=float),
            heights=heights,
            widths=widths,
            mask=mask,
            ceiling=np.array([np.nan if c is None else c for c in ceiling], dtype=float),
            bounds=bounds,
            coefs=np.array([r.coefficients() for r in fitted]).reshape(-1, 6, 3),
            region_index=np.array([r.index for r in fitted], dtype=np.int64),
            raster=raster,
        )
        object.__setattr__(self, "arrays", arrays)
        object.__setattr__(self, "hand_arrays", arrays_for_model(self.model, self.grasp_type))
        object.__setattr__(self, "decay", QualityParams.from_dict(self.quality).as_array())
        # What every answer quotes of the physics, read out of the summary once.
        checked = (self.physics or {}).get("execution")
        regions: dict[int, PhysicsSummary] = {
            int(region): PhysicsSummary(
                held_fraction=float(part["held_fraction"]),
                directions={k: float(v) for k, v in part["directions"].items()},
                samples=int(part["n"]),
            )
            for region, part in (self.physics or {}).get("regions", {}).items()
            if part.get("n")
        }
        object.__setattr__(self, "physics_regions", regions)
        object.__setattr__(
            self, "physics_execution", None if checked is None else Execution(**checked)
        )

    @classmethod
    def from_store(
        cls, table_set: Any, region_rows: list[Any], execution: Execution | None = None
    ) -> GraspTable:
        """From the ORM rows of a table set and its regions; ``execution``: the hand's current
        defaults, where they changed since the build (they are not part of the fit)."""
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
        model = HandModel.from_json(table_set.hand_model)
        if execution is not None and execution != model.execution:
            model = replace(model, execution=execution)
        return cls(
            version=int(table_set.version),
            model=model,
            grid=params["grid"],
            regions=regions,
            domain=table_set.domain,
            quality=params["quality"],
            physics=getattr(table_set, "physics", None),
            grasp_type=params.get("grasp_type", DEFAULT_GRASP_TYPE),
        )

    def region_physics(
        self, region: int | None, execution: Execution | None = None
    ) -> PhysicsSummary | None:
        """How the build's sampled grasps of ``region`` held in MuJoCo: ``held_fraction``
        (all six directions), ``directions`` (per direction) and ``samples``; None where the
        set or the region was not checked, or the checks' squeeze was made with another
        ``execution`` than this one (default: the hand's)."""
        if region is None or self.physics_execution is None:
            return None
        if self.physics_execution != (self.model.execution if execution is None else execution):
            return None
        return self.physics_regions.get(region)

    def height_span(self, width: float) -> tuple[float, float] | None:
        """The feasible grid heights at the grid width nearest ``width`` (for messages)."""
        widths = np.asarray(self.domain["widths"], dtype=float)
        heights = np.asarray(self.domain["heights"], dtype=float)
        if widths.size == 0:
            return None
        runs = self.domain["runs"][int(np.argmin(np.abs(widths - width)))]
        if not runs:
            return None
        last = int(runs[-1][0]) + int(runs[-1][1]) - 1
        return float(heights[int(runs[0][0])]), float(heights[last])

    def locate(self, height: float, width: float) -> Location:
        """Where one size falls (one compiled call: microseconds)."""
        t: TableArrays = self.arrays  # type: ignore[attr-defined]
        in_grid, feasible, r = locate(t, float(height), float(width))
        if r < 0:
            return Location(bool(in_grid), bool(feasible), -1, None)
        ref = np.empty(3)
        surface_point(t, r, float(height), float(width), ref)
        point = (float(ref[0]), float(ref[1]), float(ref[2]))
        return Location(bool(in_grid), bool(feasible), int(t.region_index[r]), point)

    def solve_one(self, height: float, width: float) -> tuple[int, FloatArray]:
        """Where one size falls and, inside a region, its configuration, in one compiled
        call: (the region index, or OUTSIDE_GRID, OUTSIDE_DOMAIN, NO_FITTED_REGION; the
        solver row (Q0 + joints,), unset unless a region holds the size). Not refined."""
        row = np.empty(self.row_size)
        code = table_solve_one(
            self.arrays,  # type: ignore[attr-defined]
            float(height),
            float(width),
            self.hand_arrays,
            self.decay,  # type: ignore[attr-defined]
            row,
        )
        return int(code), row

    @cached_property
    def packed(self) -> Any:
        """The compiled table path's arrays (:func:`service.core.table.path.pack`), made at
        the first :meth:`answer_one` or box search: a build, which never calls either, does
        not load it."""
        return pack(
            self.arrays,  # type: ignore[attr-defined]
            self.hand_arrays,
            self.decay,  # type: ignore[attr-defined]
            kinematics_for(self.model).arrays,
            finger_arrays_for(self.model, self.grasp_type),
        )

    def answer_one(self, height: float, width: float, execution: Execution) -> TablePath:
        """A request's whole table path in one compiled call (:mod:`service.core.table.path`):
        :meth:`solve_one`; where its row is not valid, :func:`climb_configuration`'s climb;
        the postures of the valid row under ``execution``."""
        clearance, force, stiffness = execution_values(execution)
        size = self.row_size
        out = np.empty(2 * size + postures_row_size(self.hand_arrays.limits.shape[0]))
        code, found = table_solve_postures(
            self.packed, float(height), float(width), REFINE_SEARCH.first_step,
            REFINE_SEARCH.last_step, REFINE_SEARCH.max_evals, clearance, force, stiffness, out,
        )  # fmt: skip
        row = out[:size]
        if code < 0 or found == NOT_VALID:
            return TablePath(int(code), row, None, False, None)
        answer = out[size : 2 * size] if found == CLIMBED else row
        return TablePath(int(code), row, answer, found == CLIMBED, out[2 * size :])

    def locate_many(self, heights: object, widths: object) -> Locations:
        """Where each size falls, vectorised over (n,)."""
        h, w = check_sizes(heights, widths)
        n = h.shape[0]
        out = Locations(
            np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.bool_),
            np.empty(n, dtype=np.int64),
            np.empty((n, 3)),
        )
        locate_many(self.arrays, h, w, *out)  # type: ignore[attr-defined]
        return out

    def in_grid(self, heights: object, widths: object) -> np.ndarray:
        return self.locate_many(heights, widths).in_grid

    def feasible(self, heights: object, widths: object) -> np.ndarray:
        """Inside the graspable domain: the grid samples at the corners of its cell are."""
        return self.locate_many(heights, widths).feasible

    def region_of(self, heights: object, widths: object) -> np.ndarray:
        """Index of the fitted region holding each size, -1 where none does."""
        return self.locate_many(heights, widths).region

    def reference_points(self, heights: object, widths: object) -> FloatArray:
        """P_T-C (n, 3) from the region's surfaces; NaN rows where no region holds the size."""
        return self.locate_many(heights, widths).reference


class TablePath(NamedTuple):
    """What :meth:`GraspTable.answer_one` found for one size."""

    code: int  # the region index, or OUTSIDE_GRID, OUTSIDE_DOMAIN, NO_FITTED_REGION (< 0)
    row: FloatArray  # the table's own row (the full search starts from its P_T-C)
    answer: FloatArray | None  # the valid row: the table's or the climb's; None if neither
    climbed: bool
    postures: FloatArray | None  # the answer's postures row (service.core.postures.compute layout)


class Location(NamedTuple):
    """Where one size falls: inside the grid, feasible, its region and P_T-C (m, in O)."""

    in_grid: bool
    feasible: bool
    region: int  # -1: no fitted region holds it
    reference: tuple[float, float, float] | None


class Locations(NamedTuple):
    """:class:`Location` for a batch, as arrays (n,), (n,), (n,), (n, 3)."""

    in_grid: np.ndarray
    feasible: np.ndarray
    region: np.ndarray
    reference: FloatArray


# A table point that misses validity does so by a hair (a joint a fraction of a degree past its
# bound where the optimum sits on the bound, or a fraction of a millimetre of height): a short
# greedy climb from it, with steps this small, finds a valid neighbour.
REFINE_SEARCH = SearchParams(first_step=0.00025, last_step=0.0000625, max_evals=120)


# Below this many sizes per thread a batch is solved on one thread: starting a thread costs
# about what the kernel spends on a few hundred sizes (a refinement: on a few).
MIN_SIZES_PER_THREAD = 2000
MIN_REFINES_PER_THREAD = 50


def _in_parts(n: int, threads: int, least: int, work: Callable[[slice], None]) -> None:
    """``work`` on consecutive slices of range(n): one, or up to ``threads`` of at least
    ``least`` items each on as many threads (the kernels release the GIL)."""
    if n == 0:
        return
    parts = max(1, min(threads, n // least))
    if parts == 1:  # one size per request is the common case: no slicing, no pool
        work(slice(0, n))
        return
    bounds = np.linspace(0, n, parts + 1).astype(int)
    with ThreadPoolExecutor(parts, thread_name_prefix="table-solve") as pool:
        done = [pool.submit(work, slice(bounds[k], bounds[k + 1])) for k in range(parts)]
        for future in done:
            future.result()


def table_configurations(
    table: GraspTable, heights: object, widths: object, refine: bool = True, threads: int = 1
) -> tuple[Configurations, np.ndarray]:
    """The online answer: P_T-C from the surfaces, then steps (ii)–(vii), compiled in one call.

    With ``refine``, sizes whose table configuration is not valid are refined by a short
    greedy search started at the table's P_T-C (no probe lattice), then, where still not
    valid, by the full greedy search from it; returns the configurations and the mask of
    refined sizes. Rows of sizes outside every region have status ``NO_REGION``. The kernels
    release the GIL: with ``threads`` > 1 a large batch is split across that many threads.
    """
    h, w = check_sizes(heights, widths)
    out, regions, valid = _solve(table, h, w, threads)
    refined = ~valid & (regions >= 0) & refine
    todo = np.flatnonzero(refined)

    def refine_part(s: slice) -> None:
        _refine(table, h, w, out, todo[s])

    _in_parts(todo.size, threads, MIN_REFINES_PER_THREAD, refine_part)
    return Configurations(h, w, out), refined


def table_configuration(
    table: GraspTable, height: float, width: float
) -> tuple[FloatArray, int, bool]:
    """:func:`table_configurations` for one size, without the batch's array handling:
    (the solver row (Q0 + joints,), the region or -1, whether it was refined)."""
    h = np.array([float(height)])
    w = np.array([float(width)])
    out, regions, valid = _solve(table, h, w)
    refined = bool(not valid[0] and regions[0] >= 0)
    if refined:
        _refine(table, h, w, out, np.array([0]))
    return out[0], int(regions[0]), refined


def climb_configuration(
    table: GraspTable, height: float, width: float, row: FloatArray
) -> FloatArray:
    """The first refinement of one size whose table row (:meth:`GraspTable.solve_one`) is
    not valid: a short compiled climb from its P_T-C (≤ 120 solves; timed by
    ``bench/bench_table_query.py``, docs/performance.md); the row it ends on, valid or not."""
    return _search_one(table, height, width, row, REFINE_SEARCH)


def search_configuration(
    table: GraspTable, height: float, width: float, row: FloatArray
) -> FloatArray:
    """The last refinement, where the climb did not reach validity: the full greedy search
    from the table row's P_T-C (shorter from a table row than from step (i)'s start, longer
    than a climb: docs/performance.md; run it off a serving loop)."""
    return _search_one(table, height, width, row, SearchParams())


def _search_one(
    table: GraspTable, height: float, width: float, row: FloatArray, search: SearchParams
) -> FloatArray:
    start = np.asarray(row, dtype=float)[REF : REF + 3].reshape(1, 3)
    found = _search_from(table, np.array([float(height)]), np.array([float(width)]), start, search)
    return np.asarray(found.rows[0])


def _search_from(
    table: GraspTable, h: FloatArray, w: FloatArray, starts: FloatArray, search: SearchParams
) -> Configurations:
    """The greedy search of step (viii) for each size from its own start P_T-C."""
    quality = QualityParams.from_dict(table.quality)
    found = optimal_configurations(table.hand_arrays, h, w, quality, search, starts=starts)
    return found.configurations


def _solve(
    table: GraspTable, h: FloatArray, w: FloatArray, threads: int = 1
) -> tuple[FloatArray, Any, Any]:
    n = h.shape[0]
    out = np.empty((n, table.row_size))
    regions = np.empty(n, dtype=np.int64)
    valid = np.empty(n, dtype=np.bool_)

    def solve(s: slice) -> None:
        _solve_into(table, h[s], w[s], out[s], regions[s], valid[s])

    _in_parts(n, threads, MIN_SIZES_PER_THREAD, solve)
    return out, regions, valid


def _solve_into(
    table: GraspTable,
    h: FloatArray,
    w: FloatArray,
    out: FloatArray,
    regions: np.ndarray,
    valid: np.ndarray,
) -> None:
    table_solve_many(
        table.arrays,  # type: ignore[attr-defined]
        h,
        w,
        table.hand_arrays,
        table.decay,  # type: ignore[attr-defined]
        out,
        regions,
        valid,
    )


def _refine(table: GraspTable, h: FloatArray, w: FloatArray, out: FloatArray, idx: Any) -> None:
    """Rows ``idx`` of ``out``: a short climb from their P_T-C first; where that is not
    enough, the full greedy search from the same start."""
    starts = out[idx, REF : REF + 3].copy()
    for search in (REFINE_SEARCH, SearchParams()):
        better = _search_from(table, h[idx], w[idx], starts, search)
        out[idx] = better.rows
        idx = idx[~better.valid]
        starts = starts[~better.valid]
        if idx.size == 0:
            break


def optimal_with_table(
    table: GraspTable | None,
    hand: HandModel | HandArrays,
    heights: object,
    widths: object,
    quality: QualityParams,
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
