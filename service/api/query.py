"""Answering grasp queries: one object by the table, one by the optimal search, and batches.

Domain failures are :class:`~service.api.errors.ApiError` (single queries) or per-item error
bodies (batches); the HTTP layer only serialises. Table queries read nothing but the
in-memory :class:`~service.api.served.ServedTable` they are handed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from service.api.errors import ApiError
from service.api.served import HandContext, Lookup, ServedTable, hand_context, shipped_hands
from service.core import ik
from service.core.answer import HEIGHT_TOL, Pose, answer_from_row, row_valid
from service.core.hand_model import FINGER_ROLES
from service.core.quality import QualityParams
from service.core.solver import STATUS_TEXT
from service.core.tables import optimal_with_table, table_configuration, table_configurations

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


def _ungraspable(h: float, w: float, why: str) -> ApiError:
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
    return _ungraspable(h, w, why)


def no_region(served: ServedTable, h: float, w: float) -> ApiError:
    return _ungraspable(h, w, f"no fitted region of table set {served.version} covers it")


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


def pose_of(request: Any) -> Pose | None:
    pose = request.object_pose
    return None if pose is None else Pose.from_position_quaternion(pose.position, pose.orientation)


def table_row(served: ServedTable, h: float, w: float) -> tuple[Lookup, list[float]]:
    """Region, surfaces and steps (ii)–(vii) for one object: its lookup and solver row.

    Raises ``out_of_range``, or ``ungraspable`` outside the domain or without a region. The
    row is the core's online answer (``table_configurations``: refined by a short compiled
    climb where the surfaces' P_T-C just misses validity) and may still be invalid.
    """
    found = served.lookup(h, w)
    if not found.in_grid:
        raise out_of_range(served, h, w)
    if not found.feasible:
        raise outside_domain(served, h, w)
    if found.reference is None:
        raise no_region(served, h, w)
    row, _, _ = table_configuration(served.table, h, w)
    return found, row.tolist()


def table_answer(
    served: ServedTable, h: float, w: float, found: Lookup, row: list[float], pose: Pose | None
) -> dict[str, Any]:
    if not row_valid(row, h):
        raise _ungraspable(h, w, invalid_reason(served.hand, row, h))
    hand = served.hand
    return answer_from_row(
        row, h, w, hand=hand.name, root_link=hand.model.root_link, joint_names=hand.joint_names,
        method="table", table_version=served.version, region=found.region,
        world_from_object=pose,
    )  # fmt: skip


def table_query(state: Any, request: Any) -> dict[str, Any]:
    """``POST /grasp`` by the table for a validated request, in the calling thread.

    ``state`` is the app's :class:`~service.api.state.AppState`. Where the surfaces' P_T-C
    just misses validity the core refines it by a short compiled climb (≤ 120 solves, < 1 ms);
    it holds the GIL, so a worker thread would block the event loop all the same.
    """
    state.require_kernels()
    hand = resolve_hand(request.hand, state.settings.default_hand)
    served = state.served(hand)
    if served is None:
        raise state.no_table(hand)
    h, w = request.height, request.width
    found, row = table_row(served, h, w)
    return table_answer(served, h, w, found, row, pose_of(request))


def grasp_optimal(
    hand: HandContext,
    served: ServedTable | None,
    h: float,
    w: float,
    pose: Pose | None,
    quality: QualityParams,
) -> dict[str, Any]:
    """One object by the full search (steps i + viii), cold and, where the active table covers
    the size, also from its P_T-C (the better is kept); ~10 ms, run it off the event loop."""
    for name, value in (("height", h), ("width", w)):
        if value > MAX_OPTIMAL_SIZE:
            raise ApiError(
                422, "out_of_range", f"{name} {_m(value)} is above {_m(MAX_OPTIMAL_SIZE)}", name
            )
    table = None if served is None else served.table
    configs = optimal_with_table(table, hand.name, [h], [w], quality)
    row = configs.rows[0].tolist()
    if not row_valid(row, h):
        raise _ungraspable(h, w, invalid_reason(hand, row, h))
    return answer_from_row(
        row, h, w, hand=hand.name, root_link=hand.model.root_link, joint_names=hand.joint_names,
        method="optimal", world_from_object=pose,
    )  # fmt: skip


# --- batches ---------------------------------------------------------------------------------

BatchItem = dict[str, Any]  # {"index", "status", "answer" | "error"}


def _fail(index: int, exc: ApiError) -> BatchItem:
    return {"index": index, "status": exc.status, "answer": None, "error": exc.body()}


def grasp_table_batch(
    served: ServedTable, indices: list[int], requests: Sequence[Any]
) -> list[BatchItem]:
    """Table answers for many objects of one hand: one vectorised solve for all of them."""
    table = served.table
    h = np.array([r.height for r in requests], dtype=float)
    w = np.array([r.width for r in requests], dtype=float)
    out: list[BatchItem | None] = [None] * len(requests)
    where = table.locate_many(h, w)
    in_grid = where.in_grid
    feasible = where.feasible & in_grid
    region = where.region
    go = feasible & (region >= 0)
    for k in np.flatnonzero(~go).tolist():
        hk, wk = float(h[k]), float(w[k])
        exc = (
            out_of_range(served, hk, wk) if not in_grid[k]
            else outside_domain(served, hk, wk) if not feasible[k]
            else no_region(served, hk, wk)
        )  # fmt: skip
        out[k] = _fail(indices[k], exc)
    todo = np.flatnonzero(go)
    if todo.size:
        configs, _ = table_configurations(table, h[todo], w[todo])
        rows = configs.rows.tolist()
        hand = served.hand
        for k, row in zip(todo.tolist(), rows, strict=True):
            hk, wk = float(h[k]), float(w[k])
            if not row_valid(row, hk):
                out[k] = _fail(indices[k], _ungraspable(hk, wk, invalid_reason(hand, row, hk)))
                continue
            answer = answer_from_row(
                row, hk, wk, hand=hand.name, root_link=hand.model.root_link,
                joint_names=hand.joint_names, method="table", table_version=served.version,
                region=int(region[k]), world_from_object=pose_of(requests[k]),
            )  # fmt: skip
            out[k] = {"index": indices[k], "status": 200, "answer": answer, "error": None}
    return [item for item in out if item is not None]


def grasp_batch(
    items: Sequence[Any],
    *,
    default_hand: str,
    served_for: Callable[[str], ServedTable | None],
    no_table: Callable[[str], ApiError],
    validate: Callable[[Any], Any],
) -> list[BatchItem]:
    """Validate every item, group the good ones by hand, answer each group in one solve.

    ``validate`` turns a raw item into a request or raises an ``ApiError`` for it.
    """
    results: list[BatchItem] = []
    groups: dict[str, tuple[list[int], list[Any]]] = {}
    for index, raw in enumerate(items):
        try:
            request = validate(raw)
            hand = resolve_hand(request.hand, default_hand)
            if request.method != "table":
                raise ApiError(
                    422, "invalid_value", "method must be 'table' in a batch; "
                    "POST /grasp answers 'optimal' for one object", "method",
                )  # fmt: skip
        except ApiError as exc:
            results.append(_fail(index, exc))
            continue
        ids, reqs = groups.setdefault(hand, ([], []))
        ids.append(index)
        reqs.append(request)
    for hand, (ids, reqs) in groups.items():
        served = served_for(hand)
        if served is None:
            missing = no_table(hand)
            results.extend(_fail(i, missing) for i in ids)
        else:
            results.extend(grasp_table_batch(served, ids, reqs))
    results.sort(key=lambda item: item["index"])
    return results


__all__ = [
    "MAX_OPTIMAL_SIZE",
    "grasp_batch",
    "grasp_optimal",
    "hand_context",
    "pose_of",
    "resolve_hand",
    "table_query",
]
