"""The core's one entry per question: a grasp of one size or of many, by a hand's table or by
the full search, answered as a :class:`~service.core.answer.GraspAnswer` or a typed
:class:`Refusal` with its reason in words. Callers (the HTTP layer, the CLI) only map those.

A table query is one compiled call (region, surfaces, steps ii–vii); where its row just misses
validity, a short climb (≤ 1 ms); where that misses too (0.2% of sizes), the full search from
the table's P_T-C (~1 ms to 5 ms). :func:`table_grasp` stops before that search when asked and
returns a :class:`Deferred` instead, so a server can run the search off its event loop.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from service.core.answer import (
    HEIGHT_TOL,
    GraspAnswer,
    PhysicsSummary,
    Pose,
    answer_from_row,
    row_valid,
)
from service.core.hand.model import FINGER_ROLES, Execution, HandModel
from service.core.postures.compute import Postures, grasp_postures, many_postures
from service.core.solve import ik
from service.core.solve.configurations import STATUS_TEXT
from service.core.solve.quality import QualityParams
from service.core.table.grasp_table import (
    GraspTable,
    optimal_with_table,
    search_configuration,
    table_configurations,
)
from service.core.table.lookup import OUTSIDE_DOMAIN, OUTSIDE_GRID

RefusalReason = Literal["outside_grid", "outside_domain", "no_region", "no_valid_configuration"]
# The optimal search has no table grid to bound sizes; beyond 1 m no hand this service
# ships reaches around an object, and the search would only spend its budget failing.
MAX_OPTIMAL_SIZE = 1.0


@dataclass(frozen=True, slots=True)
class Refusal:
    """Why a size gets no grasp: ``reason`` for programs, ``message`` for people, and
    ``field`` the request field at fault (outside the grid: height or width)."""

    reason: RefusalReason
    message: str
    field: str | None = None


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


def _m(x: float) -> str:
    return f"{x:.6g} m"


def _ungraspable(h: float, w: float, why: str, reason: RefusalReason) -> Refusal:
    return Refusal(
        reason, f"an object of height {_m(h)} and width {_m(w)} cannot be grasped: {why}"
    )


def _outside_grid(table: GraspTable, h: float, w: float) -> Refusal:
    (h0, h1, _), (w0, w1, _) = table.grid["height"], table.grid["width"]
    name, value, lo, hi = (
        ("height", h, h0, h1) if not h0 - 1e-12 <= h <= h1 + 1e-12 else ("width", w, w0, w1)
    )
    return Refusal(
        "outside_grid",
        f"{name} {_m(value)} is beyond the grid of table set {table.version} "
        f"({_m(lo)} to {_m(hi)}); method 'optimal' searches sizes up to {_m(MAX_OPTIMAL_SIZE)}",
        name,
    )


def _outside_domain(table: GraspTable, h: float, w: float) -> Refusal:
    span = table.height_span(w)
    if span is None:
        why = f"no height is graspable near width {_m(w)} (table set {table.version})"
    else:
        why = (
            f"it lies outside the feasible domain of table set {table.version} (near width "
            f"{_m(w)} the graspable heights are {_m(span[0])} to {_m(span[1])})"
        )
    return _ungraspable(h, w, why, "outside_domain")


def _no_region(table: GraspTable, h: float, w: float) -> Refusal:
    why = f"no fitted region of table set {table.version} covers it"
    return _ungraspable(h, w, why, "no_region")


def invalid_reason(model: HandModel, row: Sequence[float], h: float) -> str:
    """Why a solved row is not a valid configuration, in words."""
    status = int(row[ik.STATUS])
    if status != ik.OK:
        return STATUS_TEXT.get(status, f"solver status {status}")
    joints = row[ik.Q0 :]
    for name, q in zip(model.actuated_joint_names, joints, strict=True):
        spec = model.joint(name)
        if not spec.lower - ik.LIMIT_TOL <= q <= spec.upper + ik.LIMIT_TOL:
            return (
                f"joint {name} would be at {q:.4f} rad, outside its range "
                f"[{spec.lower:.4f}, {spec.upper:.4f}]"
            )
    for f, role in enumerate(FINGER_ROLES):
        for k, ((lo, hi), label) in enumerate(zip(model.tip_ranges, ("11", "12"), strict=True)):
            a = row[ik.TANG + 2 * f + k]
            if not lo - ik.LIMIT_TOL <= a <= hi + ik.LIMIT_TOL:
                return (
                    f"the {role}'s contact angle theta_{label} would be {a:.4f} rad, outside "
                    f"[{lo:.4f}, {hi:.4f}]"
                )
    if row[ik.INLIM] <= 0.5:
        return "a joint or fingertip contact angle lies outside its range"
    if row[ik.HALLOW] < h - HEIGHT_TOL:
        return f"only {_m(row[ik.HALLOW])} of free height is left inside the hand"
    return "the configuration is not valid"


def row_answer(
    model: HandModel,
    row: list[float],
    h: float,
    w: float,
    *,
    method: Literal["table", "optimal"],
    table_version: int | None,
    region: int | None,
    pose: Pose | None,
    execution: Execution | None,
    physics: PhysicsSummary | None = None,
    postures: Postures | None = None,
) -> GraspAnswer | Refusal:
    """One solved row as the answer (its postures computed unless given), or why it is not
    a valid configuration."""
    if not row_valid(row, h):
        return _ungraspable(h, w, invalid_reason(model, row, h), "no_valid_configuration")
    used = model.execution if execution is None else execution
    if postures is None:
        postures = grasp_postures(model, row, h, w, used)
    return answer_from_row(
        row, h, w, hand=model.name, root_link=model.root_link,
        joint_names=model.actuated_joint_names, method=method, table_version=table_version,
        region=region, world_from_object=pose, postures=postures, execution=used,
        physics=physics,
    )  # fmt: skip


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
    postures = Postures.from_rows(found.postures.tolist(), row[ik.Q0 : ik.Q0 + n])
    return row_answer(
        table.model, row, h, w, method="table", table_version=table.version, region=region,
        pose=pose, execution=used, physics=table.region_physics(region, execution),
        postures=postures,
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
    never holds 10,000 answers (about a million containers) at once, which would make the
    garbage collector walk them all while holding the GIL, stalling every other request."""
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
        postures = many_postures(table.model, configs.rows, h[todo], w[todo], used)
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
) -> GraspAnswer | Refusal:
    """One object by the full search (steps i + viii), cold and, where ``table`` covers the
    size, also from its P_T-C (the better is kept; the answer names that table set);
    ~5 ms per search (``bench/bench_core.py``)."""
    h, w = float(height), float(width)
    for name, value in (("height", h), ("width", w)):
        if value > MAX_OPTIMAL_SIZE:
            return Refusal(
                "outside_grid", f"{name} {_m(value)} is above {_m(MAX_OPTIMAL_SIZE)}", name
            )
    covers = table is not None and table.locate(h, w).reference is not None
    used = table if covers else None
    hand = model if used is None else used.hand_arrays
    configs = optimal_with_table(used, hand, [h], [w], quality)
    return row_answer(
        model, configs.rows[0].tolist(), h, w, method="optimal",
        table_version=None if used is None else used.version, region=None, pose=pose,
        execution=execution,
    )  # fmt: skip


__all__ = [
    "MAX_OPTIMAL_SIZE",
    "Deferred",
    "Refusal",
    "finish_search",
    "invalid_reason",
    "optimal_grasp",
    "row_answer",
    "table_grasp",
    "table_grasps",
]
