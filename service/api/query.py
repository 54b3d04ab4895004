"""Answering grasp queries over HTTP: the core answers (:mod:`service.core.grasp`), this module
resolves the hand and its served table and maps the core's refusals to HTTP errors.

Table queries read nothing but the in-memory :class:`~service.api.served.ServedTable` they
are handed. What may take more than a millisecond (the full search after a climb, an optimal
search) is a separate function, for the routes to run off the event loop; batches are
:mod:`service.api.batch`'s.
"""

from __future__ import annotations

from dataclasses import replace

from service.api.errors import ApiError
from service.api.schemas import ExecutionOptions, GraspRequest
from service.api.served import ServedTable, hand_context
from service.api.state import AppState
from service.core.answer import GraspAnswer, Pose
from service.core.grasp import (
    MAX_OPTIMAL_SIZE,
    Deferred,
    Refusal,
    finish_search,
    optimal_grasp,
    table_grasp,
)
from service.core.hand.model import Execution, HandModel
from service.core.hand.roles import DEFAULT_GRASP_TYPE, DEFAULT_ORDER
from service.core.solve.quality import QualityParams


def resolve_hand(name: str | None, default: str) -> str:
    """The hand a request names (or the default). Whether the server knows it is checked
    where its table set is missing: ``AppState.no_table`` answers 422 ``unknown_hand`` for a
    hand the store does not have, 503 ``no_table`` for one without a served set."""
    return default if name is None else name


def refused(refusal: Refusal) -> ApiError:
    """The HTTP error of a core refusal: beyond the grid is ``out_of_range`` naming the field,
    every other reason ``ungraspable``."""
    if refusal.reason == "outside_grid":
        return ApiError(422, "out_of_range", refusal.message, refusal.field)
    return ApiError(422, "ungraspable", refusal.message)


def answered(result: GraspAnswer | Refusal) -> GraspAnswer:
    """The answer, or its refusal raised as the HTTP error."""
    if isinstance(result, Refusal):
        raise refused(result)
    return result


def execution_over(model: HandModel, asked: ExecutionOptions) -> Execution:
    """Execution options over the hand's defaults."""
    return replace(model.execution, **asked.model_dump(exclude_none=True))


def execution_of(request: GraspRequest, model: HandModel) -> Execution | None:
    """The request's execution parameters over the hand's defaults (None: the defaults)."""
    return None if request.execution is None else execution_over(model, request.execution)


def pose_of(request: GraspRequest) -> Pose | None:
    pose = request.object_pose
    return None if pose is None else Pose.from_position_quaternion(pose.position, pose.orientation)


def served_table(state: AppState, name: str | None, kind: str = DEFAULT_GRASP_TYPE) -> ServedTable:
    """The served table of grasp type ``kind`` of the hand a request names (or the
    default), its kernels ready; raises ``warming_up``, ``unknown_hand`` or ``no_table``."""
    state.require_kernels()
    hand = resolve_hand(name, state.settings.default_hand)
    served = state.served(hand, kind)
    if served is None:
        raise state.no_table(hand, kind)
    return served


def default_kinds(state: AppState, name: str | None) -> list[str]:
    """The grasp types a request without one tries, in :data:`DEFAULT_ORDER`: the default
    type always (its absence is the error), the others where the hand has a served set."""
    hand = resolve_hand(name, state.settings.default_hand)
    return [k for k in DEFAULT_ORDER if k == DEFAULT_GRASP_TYPE or state.served(hand, k)]


def table_query(state: AppState, request: GraspRequest) -> GraspAnswer | Deferred:
    """One object by the table, on the event loop: one compiled call (the row, where it is
    not valid, a small share of sizes, the short climb from it, and the postures;
    :mod:`service.core.table.path`; ``bench/bench_table_query.py``, docs/performance.md): in
    ``bench/bench_http.py`` a hop to a worker thread for the climb cost more server time than
    the climb. Where the climb misses too, the :class:`Deferred` query for
    :func:`finish_search`, off the loop.

    Without a grasp type, the first of :data:`DEFAULT_ORDER` whose served table takes the
    size answers (the refusal is the default type's where none does).

    ``state`` is the app's :class:`~service.api.state.AppState`. Raises ``warming_up``,
    ``unknown_hand``, ``no_table``, ``out_of_range`` or ``ungraspable``.
    """
    if request.grasp_type is not None:
        return _table_query(state, request, request.grasp_type)
    first: ApiError | None = None
    for kind in default_kinds(state, request.hand):
        try:
            return _table_query(state, request, kind)
        except ApiError as exc:
            if exc.status != 422 or exc.code == "unknown_hand":
                raise
            first = first or exc
    assert first is not None  # the default type is always tried
    raise first


def _table_query(state: AppState, request: GraspRequest, kind: str) -> GraspAnswer | Deferred:
    table = served_table(state, request.hand, kind).table
    result = table_grasp(
        table, request.height, request.width, pose=pose_of(request), full_search=False,
        execution=execution_of(request, table.model),
    )  # fmt: skip
    return result if isinstance(result, Deferred) else answered(result)


def searched(query: Deferred) -> GraspAnswer:
    """A deferred table query by the full search (the few sizes the climb misses,
    docs/performance.md; off the loop)."""
    return answered(finish_search(query))


def grasp_optimal(
    model: HandModel,
    served: ServedTable | None,
    h: float,
    w: float,
    pose: Pose | None,
    quality: QualityParams,
    execution: Execution | None = None,
    kind: str = DEFAULT_GRASP_TYPE,
) -> GraspAnswer:
    """One object by the full search of grasp type ``kind`` (far longer than a table answer:
    ``bench/bench_core.py``, docs/performance.md); run it off the loop."""
    table = None if served is None else served.table
    return answered(
        optimal_grasp(model, table, h, w, quality, pose=pose, execution=execution, kind=kind)
    )


__all__ = [
    "MAX_OPTIMAL_SIZE",
    "answered",
    "default_kinds",
    "execution_of",
    "execution_over",
    "grasp_optimal",
    "hand_context",
    "pose_of",
    "refused",
    "resolve_hand",
    "searched",
    "served_table",
    "table_query",
]
