"""Answering grasp queries: one object by the table, one by the optimal search, and batches.

Domain failures are :class:`~service.api.errors.ApiError` (single queries) or per-item error
bodies (batches); the HTTP layer only serialises. Table queries read nothing but the
in-memory :class:`~service.api.served.ServedTable` they are handed. What may take more than
a millisecond (the full search after a climb, an optimal search) is a separate function, for
the routes to run off the event loop; batches are :mod:`service.api.batch`'s.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from service.api.errors import ApiError
from service.api.schemas import GraspRequest
from service.api.served import HandContext, ServedTable, hand_context, shipped_hands
from service.core import ik
from service.core.answer import HEIGHT_TOL, GraspAnswer, Pose, answer_from_row, row_valid
from service.core.hand_model import FINGER_ROLES
from service.core.lookup import OUTSIDE_DOMAIN, OUTSIDE_GRID
from service.core.quality import QualityParams
from service.core.solver import STATUS_TEXT
from service.core.tables import climb_configuration, optimal_with_table, search_configuration

# The optimal search has no table grid to bound sizes; beyond 1 m no hand this service
# ships reaches around an object, and the search would only spend its budget failing.
MAX_OPTIMAL_SIZE = 1.0
# Angles within this of a bound count as inside, as the solver's own range test does.
LIMIT_TOL = ik.LIMIT_TOL


def resolve_hand(name: str | None, default: str) -> str:
    """The hand a request names (or the default); ``unknown_hand`` if none is shipped."""
    hand = default if name is None else name
    if hand not in shipped_hands():
        raise ApiError(
            422,
            "unknown_hand",
            f"unknown hand {hand!r}; available: {', '.join(sorted(shipped_hands()))}",
            "hand",
        )
    return hand


def _m(x: float) -> str:
    return f"{x:.6g} m"


def out_of_range(served: ServedTable, h: float, w: float) -> ApiError:
    (h0, h1), (w0, w1) = served.grid_height, served.grid_width
    name, value, lo, hi = (
        ("height", h, h0, h1) if not h0 - 1e-12 <= h <= h1 + 1e-12 else ("width", w, w0, w1)
    )
    return ApiError(
        422,
        "out_of_range",
        f"{name} {_m(value)} is beyond the grid of table set {served.version} "
        f"({_m(lo)} to {_m(hi)}); method 'optimal' searches sizes up to {_m(MAX_OPTIMAL_SIZE)}",
        name,
    )


def ungraspable(h: float, w: float, why: str) -> ApiError:
    return ApiError(
        422,
        "ungraspable",
        f"an object of height {_m(h)} and width {_m(w)} cannot be grasped: {why}",
    )


def outside_domain(served: ServedTable, h: float, w: float) -> ApiError:
    span = served.height_span(w)
    if span is None:
        why = f"no height is graspable near width {_m(w)} (table set {served.version})"
    else:
        why = (
            f"it lies outside the feasible domain of table set {served.version} (near width "
            f"{_m(w)} the graspable heights are {_m(span[0])} to {_m(span[1])})"
        )
    return ungraspable(h, w, why)


def no_region(served: ServedTable, h: float, w: float) -> ApiError:
    return ungraspable(h, w, f"no fitted region of table set {served.version} covers it")


def invalid_reason(hand: HandContext, row: Sequence[float], h: float) -> str:
    """Why a solved row is not a valid configuration, in words."""
    status = int(row[ik.STATUS])
    if status != ik.OK:
        return STATUS_TEXT.get(status, f"solver status {status}")
    joints = row[ik.Q0 : ik.Q0 + 16]
    for name, (lo, hi), q in zip(hand.joint_names, hand.limits, joints, strict=True):
        if not lo - LIMIT_TOL <= q <= hi + LIMIT_TOL:
            return f"joint {name} would be at {q:.4f} rad, outside its range [{lo:.4f}, {hi:.4f}]"
    for f, role in enumerate(FINGER_ROLES):
        for k, ((lo, hi), label) in enumerate(
            zip(hand.model.tip_ranges, ("11", "12"), strict=True)
        ):
            a = row[ik.TANG + 2 * f + k]
            if not lo - LIMIT_TOL <= a <= hi + LIMIT_TOL:
                return (
                    f"the {role}'s contact angle theta_{label} would be {a:.4f} rad, outside "
                    f"[{lo:.4f}, {hi:.4f}]"
                )
    if row[ik.INLIM] <= 0.5:
        return "a joint or fingertip contact angle lies outside its range"
    if row[ik.HALLOW] < h - HEIGHT_TOL:
        return f"only {_m(row[ik.HALLOW])} of free height is left inside the hand"
    return "the configuration is not valid"


def pose_of(request: GraspRequest) -> Pose | None:
    pose = request.object_pose
    return None if pose is None else Pose.from_position_quaternion(pose.position, pose.orientation)


# --- one object by the table -----------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class TableQuery:
    """One object's table row. Where the surfaces' P_T-C just misses validity the row is
    refined: first by a short climb, in :func:`table_query`; where that is not enough,
    ``start`` keeps the table's row and :func:`searched` runs the full search from it."""

    served: ServedTable
    height: float
    width: float
    region: int
    row: list[float]
    pose: Pose | None
    start: list[float] | None = None

    @property
    def needs_search(self) -> bool:
        return self.start is not None


def table_query(state: Any, request: GraspRequest) -> TableQuery:
    """Region, surfaces and steps (ii)–(vii) for one object: one compiled call (median 7 µs);
    where its row is not valid (3.5% of sizes), the short climb too (median 0.3 ms, at most
    1 ms; ``bench/bench_table_query.py``). On the event loop: in ``bench/bench_http.py`` a hop
    to a worker thread for the climb cost more server time than the climb.

    ``state`` is the app's :class:`~service.api.state.AppState`. Raises ``warming_up``,
    ``unknown_hand``, ``no_table``, ``out_of_range``, or ``ungraspable`` outside the domain
    or without a region.
    """
    state.require_kernels()
    hand = resolve_hand(request.hand, state.settings.default_hand)
    served = state.served(hand)
    if served is None:
        raise state.no_table(hand)
    h, w = request.height, request.width
    region, solved = served.table.solve_one(h, w)
    if region < 0:
        raise (
            out_of_range(served, h, w) if region == OUTSIDE_GRID
            else outside_domain(served, h, w) if region == OUTSIDE_DOMAIN
            else no_region(served, h, w)
        )  # fmt: skip
    pose = pose_of(request)
    row = solved.tolist()
    if row_valid(row, h):
        return TableQuery(served, h, w, region, row, pose)
    climbed = climb_configuration(served.table, h, w, solved).tolist()
    if row_valid(climbed, h):
        return TableQuery(served, h, w, region, climbed, pose)
    return TableQuery(served, h, w, region, climbed, pose, start=row)


def searched(query: TableQuery) -> TableQuery:
    """The query with the full search's row (0.2% of sizes, ~1 ms; off the event loop)."""
    assert query.start is not None, "only a query whose climb missed needs the full search"
    start = np.asarray(query.start)
    row = search_configuration(query.served.table, query.height, query.width, start)
    return replace(query, row=row.tolist(), start=None)


def table_answer(query: TableQuery) -> GraspAnswer:
    """The answer of a table query; ``ungraspable`` if its row is not valid."""
    served, h, w, row = query.served, query.height, query.width, query.row
    if not row_valid(row, h):
        raise ungraspable(h, w, invalid_reason(served.hand, row, h))
    hand = served.hand
    return answer_from_row(
        row, h, w, hand=hand.name, root_link=hand.model.root_link, joint_names=hand.joint_names,
        method="table", table_version=served.version, region=query.region,
        world_from_object=query.pose,
    )  # fmt: skip


# --- one object by the full search -----------------------------------------------------------


def grasp_optimal(
    hand: HandContext,
    served: ServedTable | None,
    h: float,
    w: float,
    pose: Pose | None,
    quality: QualityParams,
) -> GraspAnswer:
    """One object by the full search (steps i + viii), cold and, where the active table covers
    the size, also from its P_T-C (the better is kept; the answer names that table set);
    ~5 ms per search (``bench/bench_core.py``), run it off the event loop."""
    for name, value in (("height", h), ("width", w)):
        if value > MAX_OPTIMAL_SIZE:
            raise ApiError(
                422, "out_of_range", f"{name} {_m(value)} is above {_m(MAX_OPTIMAL_SIZE)}", name
            )
    covers = served is not None and served.lookup(h, w).reference is not None
    table = served.table if served is not None and covers else None
    configs = optimal_with_table(table, hand.name, [h], [w], quality)
    row = configs.rows[0].tolist()
    if not row_valid(row, h):
        raise ungraspable(h, w, invalid_reason(hand, row, h))
    return answer_from_row(
        row, h, w, hand=hand.name, root_link=hand.model.root_link, joint_names=hand.joint_names,
        method="optimal", table_version=None if table is None else table.version,
        world_from_object=pose,
    )  # fmt: skip


__all__ = [
    "MAX_OPTIMAL_SIZE",
    "TableQuery",
    "grasp_optimal",
    "hand_context",
    "resolve_hand",
    "searched",
    "table_answer",
    "table_query",
]
