"""A table query's whole compiled path in one call: locate the size, solve its row (steps
ii–vii); where that row is not valid, the short climb from its P_T-C
(``grasp_table.REFINE_SEARCH``); and, for a valid row, its postures and approach.

Why one call: from Python, the climb's wrapper alone (a batch search's set-up for one size)
cost more than its solves, and each compiled entry costs a dispatch.
Why the table's arrays travel packed in a one-item ``numba.typed.List``: numba unboxes every
array it is handed at every call, and the table, the hand's solver, kinematics and finger
arrays are dozens of arrays (unboxing them can cost as much as the computation); a typed
list is handed over as one object, for a fraction of that. ``bench/bench_http.py`` measures the
route (docs/performance.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from numba.typed import List

from service.core.hand.arrays import FloatArray, HandArrays, KinematicArrays
from service.core.kinematics.tree import pose_scratch
from service.core.postures.compute import FingerArrays, postures_one
from service.core.search.greedy import search_one
from service.core.solve.ik import is_valid
from service.core.solve.layout import HALLOW, INLIM, Q0, REF, STATUS
from service.core.table.lookup import TableArrays, table_solve_one

# What table_solve_postures found for a size inside a region.
TABLE_ROW = 0  # the table's own row is valid; postures of it
CLIMBED = 1  # the climb from it reached a valid row; postures of that
NOT_VALID = 2  # neither is valid: no postures (the caller goes on to the full search)


@njit(cache=True, nogil=True)
def pack(
    table: TableArrays,
    hand: HandArrays,
    decay: FloatArray,
    kinematics: KinematicArrays,
    fingers: FingerArrays,
) -> Any:
    """The arrays :func:`table_solve_postures` reads, as its one-item typed list. Made in
    compiled code, which numba caches: made from Python, a typed list of this type compiles
    its methods in every process, which takes longer than loading them cached."""
    packed = List()
    packed.append((table, hand, decay, kinematics, fingers))
    return packed


@njit(cache=True, nogil=True)
def _valid(row: FloatArray, h: float) -> bool:
    return bool(is_valid(row[STATUS], row[INLIM], row[HALLOW], h))


@njit(cache=True, nogil=True)
def table_solve_postures(
    packed: Any,
    h: float,
    w: float,
    first_step: float,
    last_step: float,
    max_evals: int,
    clearance: float,
    force: float,
    stiffness: float,
    out: FloatArray,
) -> tuple[int, int]:
    """:func:`~service.core.table.lookup.table_solve_one` into ``row``; where that row is not
    valid, the greedy climb (steps and evaluations as in ``SearchParams``) from its P_T-C
    into ``climbed``; then :func:`~service.core.postures.compute.postures_one` of the valid one
    under the execution parameters into ``postures``. ``out`` is the three one after the
    other (row, climbed: ``layout.row_size(n)`` each; postures: ``postures_row_size(n)``).
    Returns (the lookup's code: a region index or a negative refusal, TABLE_ROW, CLIMBED or
    NOT_VALID). ``packed``: :func:`pack`'s list."""
    t, hand, decay, kin, fa = packed[0]
    size = Q0 + hand.limits.shape[0]
    row = out[:size]
    climbed = out[size : 2 * size]
    postures = out[2 * size :]
    code = table_solve_one(t, h, w, hand, decay, row)
    if code < 0:
        return code, NOT_VALID
    found = TABLE_ROW
    answer = row
    if not _valid(row, h):
        rot, pos = pose_scratch(hand.kin)
        scratch = np.empty(Q0 + hand.limits.shape[0])
        start = row[REF : REF + 3].copy()
        search_one(
            h, w, start, hand, decay, first_step, last_step, max_evals, False, climbed,
            scratch, rot, pos,
        )  # fmt: skip
        if not _valid(climbed, h):
            return code, NOT_VALID
        found = CLIMBED
        answer = climbed
    postures_one(kin, fa, answer, h, w, clearance, force, stiffness, postures)
    return code, found


__all__ = ["CLIMBED", "NOT_VALID", "TABLE_ROW", "pack", "table_solve_postures"]
