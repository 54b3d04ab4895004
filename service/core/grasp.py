"""The core's one entry per question: a grasp of one size or of many, by a hand's table or by
the full search, answered as a :class:`~service.core.answer.GraspAnswer` or a typed
:class:`Refusal` with its reason in words. Callers (the HTTP layer, the CLI) only map those.

A table query is one compiled call (region, surfaces, steps ii–vii); where its row just misses
validity, a short climb; where that misses too (few sizes), the full search from the table's
P_T-C, which takes longer (each measured: docs/performance.md). :func:`table_grasp` stops
before that search when asked and returns a :class:`Deferred` instead, so a server can run the
search off its event loop.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from service.core.answer import (
    GraspAnswer,
    Pose,
    Refusal,
    metres,
    row_answer,
    ungraspable,
)
from service.core.box.grasps import Box, BoxGrasp, BoxRefusal, Support, box_grasps
from service.core.hand.canonical import arrays_for_model
from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE
from service.core.postures.compute import Postures, many_postures
from service.core.solve import layout
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import (
    GraspTable,
    optimal_with_table,
    search_configuration,
    table_configurations,
)
from service.core.table.lookup import OUTSIDE_DOMAIN, OUTSIDE_GRID

# The optimal search has no table grid to bound sizes; beyond 1 m no hand this service
# ships reaches around an object, and the search would only spend its budget failing.
MAX_OPTIMAL_SIZE = 1.0


@dataclass(frozen=True, slots=True)
class Deferred:
    """A table query whose climb missed validity: :func:`finish_search` completes it."""

    table: GraspTable
    height: float
    width: float
    region: int
    start: list[float]
    pose: Pose | None
    execution: Execution | None = None


def _outside_grid(table: GraspTable, h: float, w: float) -> Refusal:
    (h0, h1, _), (w0, w1, _) = table.grid["height"], table.grid["width"]
    name, value, lo, hi = (
        ("height", h, h0, h1) if not h0 - 1e-12 <= h <= h1 + 1e-12 else ("width", w, w0, w1)
    )
    return Refusal(
        "outside_grid",
        f"{name} {metres(value)} is beyond the grid of table set {table.version} "
        f"({metres(lo)} to {metres(hi)}); method 'optimal' searches sizes up to "
        f"{metres(MAX_OPTIMAL_SIZE)}",
        name,
    )


def _outside_domain(table: GraspTable, h: float, w: float) -> Refusal:
    span = table.height_span(w)
    if span is None:
        why = f"no height is graspable near width {metres(w)} (table set {table.version})"
    else:
        why = (
            f"it lies outside the feasible domain of table set {table.version} (near width "
            f"{metres(w)} the graspable heights are {metres(span[0])} to {metres(span[1])})"
        )
    return ungraspable(h, w, why, "outside_domain")


def _no_region(table: GraspTable, h: float, w: float) -> Refusal:
    why = f"no fitted region of table set {table.version} covers it"
    return ungraspable(h, w, why, "no_region")


def table_grasp(
    table: GraspTable,
    height: float,
    width: float,
    *,
    pose: Pose | None = None,
    full_search: bool = True,
    execution: Execution | None = None,
) -> GraspAnswer | Refusal | Deferred:
    """One object by the table (``pose``: the object frame in the caller's world frame;
    ``execution``: the request's, default the hand's). With ``full_search=False`` a query
    whose climb misses comes back :class:`Deferred`."""
    h, w = float(height), float(width)
    used = table.model.execution if execution is None else execution
    found = table.answer_one(h, w, used)
    region = found.code
    if region < 0:
        return (
            _outside_grid(table, h, w) if region == OUTSIDE_GRID
            else _outside_domain(table, h, w) if region == OUTSIDE_DOMAIN
            else _no_region(table, h, w)
        )  # fmt: skip
    if found.answer is None or found.postures is None:  # neither the row nor its climb
        deferred = Deferred(table, h, w, region, found.row.tolist(), pose, execution)
        return finish_search(deferred) if full_search else deferred
    row = found.answer.tolist()
    n = len(table.model.actuated_joint_names)
    postures = Postures.from_rows(found.postures.tolist(), layout.joints(row, n))
    return row_answer(
        table.model, row, h, w, method="table", table_version=table.version, region=region,
        pose=pose, execution=used, physics=table.region_physics(region, execution),
        postures=postures, kind=table.grasp_type,
    )  # fmt: skip


def finish_search(query: Deferred) -> GraspAnswer | Refusal:
    """A deferred table query, by the full search from its table row's P_T-C."""
    start = np.asarray(query.start)
    row = search_configuration(query.table, query.height, query.width, start).tolist()
    return row_answer(
        query.table.model, row, query.height, query.width, method="table",
        table_version=query.table.version, region=query.region, pose=query.pose,
        execution=query.execution,
        physics=query.table.region_physics(query.region, query.execution),
        kind=query.table.grasp_type,
    )  # fmt: skip


def table_grasps(
    table: GraspTable,
    heights: Sequence[float],
    widths: Sequence[float],
    poses: Sequence[Pose | None] | None = None,
    threads: int = 1,
    executions: Sequence[Execution | None] | None = None,
) -> Iterator[GraspAnswer | Refusal]:
    """Many objects by the table, lazily: one vectorised solve (refined where needed) for all
    and one compiled pass for their postures at the first answer taken, then each answer
    built as it is taken, in order (``list(...)`` for them all).

    Why lazily: a caller that serialises each answer as it comes (``POST /grasp/batch``)
    never holds 10,000 answers (their many lists) at once, which would make the garbage
    collector walk them all while holding the GIL, stalling every other request."""
    h = np.asarray(heights, dtype=float)
    w = np.asarray(widths, dtype=float)
    where = table.locate_many(h, w)
    in_grid = where.in_grid
    feasible = where.feasible & in_grid
    go = feasible & (where.region >= 0)
    todo = np.flatnonzero(go)
    position = np.full(h.size, -1, dtype=np.int64)
    position[todo] = np.arange(todo.size)
    if todo.size:
        configs, _ = table_configurations(table, h[todo], w[todo], threads=threads)
        asked = [None] * todo.size if executions is None else [executions[k] for k in todo.tolist()]
        used = [table.model.execution if e is None else e for e in asked]
        postures = many_postures(
            table.model, configs.rows, h[todo], w[todo], used, table.grasp_type
        )
    for k, n in enumerate(position.tolist()):
        hk, wk = float(h[k]), float(w[k])
        if n < 0:
            yield (
                _outside_grid(table, hk, wk) if not in_grid[k]
                else _outside_domain(table, hk, wk) if not feasible[k]
                else _no_region(table, hk, wk)
            )  # fmt: skip
            continue
        region = int(where.region[k])
        yield row_answer(
            table.model, configs.rows[n].tolist(), hk, wk, method="table",
            table_version=table.version, region=region,
            pose=None if poses is None else poses[k], execution=used[n],
            physics=table.region_physics(region, used[n]), postures=postures[n],
            kind=table.grasp_type,
        )  # fmt: skip


def optimal_grasp(
    model: HandModel,
    table: GraspTable | None,
    height: float,
    width: float,
    quality: QualityParams,
    *,
    pose: Pose | None = None,
    execution: Execution | None = None,
    kind: str = DEFAULT_GRASP_TYPE,
) -> GraspAnswer | Refusal:
    """One object by the full search (steps i + viii) of grasp type ``kind`` (``table``'s,
    when given), cold and, where ``table`` covers the size, also from its P_T-C (the better
    is kept; the answer names that table set); each search timed by ``bench/bench_core.py``
    (docs/performance.md)."""
    kind = kind if table is None else table.grasp_type
    h, w = float(height), float(width)
    for name, value in (("height", h), ("width", w)):
        if value > MAX_OPTIMAL_SIZE:
            return Refusal(
                "outside_grid", f"{name} {metres(value)} is above {metres(MAX_OPTIMAL_SIZE)}", name
            )
    covers = table is not None and table.locate(h, w).reference is not None
    used = table if covers else None
    hand = arrays_for_model(model, kind) if used is None else used.hand_arrays
    configs = optimal_with_table(used, hand, [h], [w], quality)
    return row_answer(
        model, configs.rows[0].tolist(), h, w, method="optimal",
        table_version=None if used is None else used.version, region=None, pose=pose,
        execution=execution, kind=kind,
    )  # fmt: skip


__all__ = [
    "MAX_OPTIMAL_SIZE",
    "Box",
    "BoxGrasp",
    "BoxRefusal",
    "Deferred",
    "GraspAnswer",
    "Refusal",
    "Support",
    "box_grasps",
    "finish_search",
    "optimal_grasp",
    "table_grasp",
    "table_grasps",
]
